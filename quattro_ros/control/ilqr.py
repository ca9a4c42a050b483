"""iLQR and iLQR-TF: the solver, stage by stage.

Problem: minimize over U [T, m]

    J(U) = sum_t 1/2 |x_t - r_t|^2_Q + 1/2 |u_t - u_ref,t|^2_R + 1/2 |x_T - r_T|^2_Qf
    s.t.   x_{t+1} = f(x_t, u_t),  u_min <= u_t <= u_max,  x_0 given.

Shapes: x [n], X [T+1, n], U [T, m], k [T, m], K [T, m, n], A [T, n, n], B [T, n, m].

``exact_step`` is one iteration of exact iLQR: linearize the dynamics along
(X, U), run the ``backward_pass`` (cost expansion, Riccati recursion, gains),
then the ``forward_pass``: closed-loop rollouts with step sizes alpha = 1, 1/2,
1/4, ... until the cost drops (a NaN cost counts as +inf, so a bad step is never
taken).

``tf_step`` is one iteration of iLQR-TF (paper Section III.D): linearize only the
last ``p`` steps, run the ``partial_backward_pass`` there (the exact "prompt"
gains), let the predictor fill in the gains of steps 0..T-p-1, then the same
forward pass. When it yields no step (the prompt's pass is not positive
definite, the prediction fails - raises, is non-finite, has the wrong shape, is
over its time budget - or no step size lowers the cost) it is a ``Fallback``.

``recycled_step`` is the full backward pass on the newest derivatives the solve
has for each step (this iteration's prompt, earlier iterations, earlier solves
passed in as ``prior``), no new linearization, and a forward pass; it is taken
only with a step size of at least ``tf_min_alpha``.

``solve`` is a short loop over a ``SolveState``: ``choose_steps`` orders the
kinds of step (``StepKind``) the iteration tries, ``take_step`` runs them until
one gives a step, ``stop_reason`` says whether the solve ends there (a
``StopReason``) and ``advance`` moves the state to the step. The kinds:

- ``CHORD``: with ``recycled_first`` (``SolverSettings.recycle_every``) the solve
  begins with recycled steps on the ``prior`` (either solver): consecutive MPC
  problems differ little, and with costly derivatives one backward and one
  forward pass on the last solve's derivatives often lands where a freshly
  linearized iteration would. Up to ``recycle_steps`` of them run in a row (a
  chord method) until one is not taken; with ``recycle_check`` each after the
  first starts with its backward pass alone, and when that expects no decrease
  worth the stopping test the solve ends before its forward pass (``CHECKED``).
- ``CONFIRM``: with ``tf_confirm``, a predicted step that passes the stopping
  test ends the solve only when the recycled pass at the next iteration expects
  no decrease worth the test either (``CONFIRMED``, no forward pass); otherwise
  it is a recycled step like any other.
- ``PREDICTED``: ``tf_step``, while iLQR-TF iterations are open (after
  ``exact_first`` exact ones, up to ``tf_max_predicted`` of them).
- ``RECYCLED``: after a ``Fallback``, ``recycled_step`` (``tf_recycle``),
  unless a chord or confirm step of the same iteration has just failed on the
  same derivatives.
- ``EXACT``: ``exact_step``, which every iteration falls back on.

The solve stops when the cost change passes ``SolverSettings.converged``
(``CONVERGED``; after a predicted step only if the exact prompt's expected
decrease passes it too: a prediction that moves the front of the horizon too
little must not end a solve whose tail still shows a gap), when no step size
lowers the cost but the backward pass expects no decrease worth the test and the
best trial is within ``tolerance_abs`` (``AT_OPTIMUM``, see ``unimproved``: the
plan is at the optimum, where rounding decides whether a trial lowers the cost),
on a check (``CHECKED``, ``CONFIRMED``), after ``max_iterations``
(``MAX_ITERATIONS``), or when no step is taken with regularization at ``mu_max``
(``NO_DESCENT``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import Enum, StrEnum
from typing import NamedTuple, Protocol

import numpy as np

from ..systems.base import DynamicsModel, QuadraticCost
from .backward import backward_pass, trajectory_cost
from .predictor import PredictorError, gains_to_tokens, tokens_to_gains
from .settings import SolverSettings

PHASES = ("linearize", "backward", "predict", "forward")


class StateCost(Protocol):
    """Further state costs beside the quadratic one, e.g. residuals on a MuJoCo model's sensors.

    ``value(X)``: their sum over the states ``X [T+1, n]``; ``expand(X)``: their gradient
    ``[T+1, n]`` and (Gauss-Newton) Hessian ``[T+1, n, n]`` at each state.
    """

    def value(self, X: np.ndarray) -> float: ...

    def expand(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass
class Problem:
    """A horizon's worth of optimal control: model, cost, references and limits, and optionally
    further state costs (``StateCost``)."""

    model: DynamicsModel
    cost: QuadraticCost
    Xref: np.ndarray  # [T+1, n]
    Uref: np.ndarray  # [T, m]
    u_min: np.ndarray  # [m]
    u_max: np.ndarray  # [m]
    extra: StateCost | None = None
    _expanded: tuple = field(default=(None, None, None), repr=False)  # (X, Gx, Gxx) of the last expand

    @property
    def horizon(self) -> int:
        return self.Uref.shape[0]

    def extra_terms(self, X: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``extra.expand(X)``, computed once per nominal trajectory (a solve's passes share it)."""
        if self.extra is None:
            return None, None
        if self._expanded[0] is not X:
            self._expanded = (X, *self.extra.expand(X))
        return self._expanded[1], self._expanded[2]


@dataclass
class ILQRResult:
    X: np.ndarray
    U: np.ndarray
    k: np.ndarray
    K: np.ndarray
    cost: float
    initial_cost: float
    iterations: int
    converged: bool
    reason: "StopReason"
    fallbacks: int = 0
    recycled_fallbacks: int = 0   # fallbacks answered by the recycled step (no exact iteration)
    recycled_first: bool = False  # the prior's derivatives answered the first iteration (step or stop)
    predicted_iterations: int = 0
    fallback_reasons: list = field(default_factory=list)
    timings_ms: dict = field(default_factory=lambda: {p: 0.0 for p in PHASES})
    jacobians: "Jacobians | None" = None   # the newest derivatives of every step, for the next solve's prior

    @property
    def total_ms(self) -> float:
        return sum(self.timings_ms.values())


class PhaseTimer:
    """Wall time in ms per phase of ``PHASES``: ``with timer.phase("backward"): ...``.

    Phases do not nest. A plain class rather than a generator context manager: it runs
    a few times per iteration, and an iteration can take well under 0.1 ms.
    """

    __slots__ = ("ms", "_phase", "_start")

    def __init__(self):
        self.ms = {p: 0.0 for p in PHASES}

    def phase(self, name: str) -> "PhaseTimer":
        self._phase = name
        return self

    def __enter__(self):
        self._start = time.perf_counter()

    def __exit__(self, *exc):
        self.ms[self._phase] += (time.perf_counter() - self._start) * 1e3


def shift_steps(M: np.ndarray, shift: int) -> np.ndarray:
    """Per-step values for a horizon ``shift`` steps later: drop the first ``shift``, repeat the last."""
    return np.concatenate([M[shift:], np.repeat(M[-1:], shift, axis=0)]) if shift else M.copy()


class Jacobians:
    """A [T, n, n], B [T, n, m] along the current nominal trajectory, filled from the back.

    An iLQR-TF step needs the last ``p`` steps only, the exact pass all T; after a
    failed prediction the exact pass linearizes just the steps still missing.
    Steps that are not valid keep the newest derivatives they had (an earlier
    iteration's, or ``prior``'s: an earlier solve's, shifted to this horizon), which
    ``recycled_step`` uses when ``known`` covers every step.
    """

    def __init__(self, model: DynamicsModel, T: int, prior: "tuple[np.ndarray, np.ndarray] | None" = None):
        self.model, self.T = model, T
        self.A = np.empty((T, model.n, model.n))
        self.B = np.empty((T, model.n, model.m))
        self.known = prior is not None
        if prior is not None:
            self.A[:], self.B[:] = prior
        self.valid = 0  # steps T - valid .. T-1 hold the derivatives along the current (X, U)

    def cover(self, X, U, steps: int) -> None:
        """Make the last ``steps`` steps valid along (X, U)."""
        if self.valid < steps:
            lo, hi = self.T - steps, self.T - self.valid
            self.A[lo:hi], self.B[lo:hi] = self.model.linearize(X[lo:hi], U[lo:hi])
            self.valid = steps
            self.known = self.known or steps == self.T

    def invalidate(self) -> None:
        """The nominal trajectory moved: every derivative is stale."""
        self.valid = 0

    def shifted(self, shift: int) -> "tuple[np.ndarray, np.ndarray] | None":
        """The derivatives for a horizon ``shift`` steps later (the last step repeated), or None."""
        if not self.known or not 0 <= shift < self.T:
            return None
        return shift_steps(self.A, shift), shift_steps(self.B, shift)


class Regularization:
    """Levenberg-Marquardt ``mu`` on Quu: raised when a pass or a step fails, lowered after a step."""

    __slots__ = ("mu", "_s")

    def __init__(self, settings: SolverSettings):
        self.mu, self._s = settings.mu_init, settings

    @property
    def at_max(self) -> bool:
        return self.mu >= self._s.mu_max

    def increase(self) -> None:
        self.mu = min(self.mu * self._s.mu_factor, self._s.mu_max)

    def decrease(self) -> None:
        self.mu = max(self.mu / self._s.mu_factor, self._s.mu_min)


@dataclass
class Step:
    """What an iteration proposes: the next nominal trajectory and its cost."""

    X: np.ndarray
    U: np.ndarray
    J: float
    # iLQR-TF: the exact prompt's own expected decrease passes the stopping test.
    tail_converged: bool = True
    # No step size lowered the cost, which changed by less than tolerance_abs: keep the plan, stop.
    at_optimum: bool = False
    # at_optimum from the backward pass alone (its expected decrease), no forward pass run.
    checked: bool = False


class Fallback(NamedTuple):
    """Why an iLQR-TF iteration gave no step (the exact pass then runs)."""

    reason: str


class StepKind(Enum):
    """The steps an iteration may take, as ``choose_steps`` orders them."""

    CONFIRM = "confirm"      # a predicted stop stands only if the full pass on the derivatives at hand agrees
    CHORD = "chord"          # the full pass on the prior's derivatives, at the start of a recycling solve
    PREDICTED = "predicted"  # iLQR-TF: the exact prompt, the predicted rest (``tf_step``)
    RECYCLED = "recycled"    # the full pass on the derivatives at hand, after a rejected prediction
    EXACT = "exact"          # the whole horizon linearized, the full pass (``exact_step``)


class StopReason(StrEnum):
    """Why a solve stopped: ``ILQRResult.reason``, and the text the MPC's reports carry."""

    CONVERGED = "converged"
    AT_OPTIMUM = "converged (no step lowered the cost; all within tolerance_abs)"   # see ``unimproved``
    CONFIRMED = "converged (predicted, confirmed by the recycled pass)"             # tf_confirm
    CHECKED = "converged (the recycled pass expects no decrease worth the test)"    # recycle_check
    NO_DESCENT = "no descent step (regularization at its maximum)"
    MAX_ITERATIONS = "max_iterations"
    TIME_BUDGET = "time_budget_ms (the next iteration would end after it)"

    @property
    def converged(self) -> bool:
        return self not in (StopReason.NO_DESCENT, StopReason.MAX_ITERATIONS, StopReason.TIME_BUDGET)


@dataclass(slots=True)
class SolveState:
    """One solve between its iterations: what it was given, the nominal trajectory with its gains,
    derivatives and regularization, which steps are still open to it, and its result's counts."""

    problem: Problem
    settings: SolverSettings
    timer: PhaseTimer
    predictor: object
    on_backward: object
    exact_first: int
    result: ILQRResult
    X: np.ndarray
    U: np.ndarray
    J: float
    k: np.ndarray
    K: np.ndarray
    jac: Jacobians
    reg: Regularization
    predicting: bool           # iLQR-TF iterations are still open (``tf_max_predicted``)
    chording: bool             # chord steps are still open: each so far was taken
    confirming: bool = False   # the last step was a predicted stop that the recycled pass must confirm


def evaluate(problem: Problem, X: np.ndarray, U: np.ndarray) -> float:
    c = problem.cost
    J = trajectory_cost(X, U, problem.Xref, problem.Uref, c.Q, c.R, c.Qf)
    if problem.extra is not None and np.isfinite(J):
        J += problem.extra.value(X)
        return J if np.isfinite(J) else np.inf
    return J


def backward(problem: Problem, A, B, X, U, mu: float, t_stop: int, k, K):
    """Backward pass over steps t_stop..T-1; see ``control.backward.backward_pass``.

    Returns (ok, dV1, dV2, s, S), with the value function (s [n], S [n, n]) at t_stop.
    """
    n = X.shape[1]
    s, S = np.empty(n), np.empty((n, n))
    c = problem.cost
    Gx, Gxx = problem.extra_terms(X)
    ok, dV1, dV2 = backward_pass(A, B, X, U, problem.Xref, problem.Uref, c.Q, c.R, c.Qf,
                                 problem.u_min, problem.u_max, mu, t_stop, k, K, s, S, Gx, Gxx)
    return ok, dV1, dV2, s, S


def partial_backward_pass(problem: Problem, A, B, X, U, p: int, mu: float, k, K) -> tuple[bool, float]:
    """Exact gains of the last ``p`` steps into k[T-p:], K[T-p:] (A, B need only those steps).

    Returns (ok, expected decrease dV1 + dV2 of those steps).
    """
    ok, dV1, dV2, _, _ = backward(problem, A, B, X, U, mu, U.shape[0] - p, k, K)
    return ok, dV1 + dV2


def forward_pass(problem: Problem, X, U, k, K, J: float, alphas):
    """Line search: the first alpha whose closed-loop rollout lowers the cost.

    Returns (accepted, X_new, U_new, J_new, alpha); when nothing is accepted,
    J_new is the lowest cost any trial reached (for the convergence test).

    A model with ``rollout_feedback_many`` and ``rollout_batch`` > 1 (MuJoCo's compiled forward
    pass, on its threads) rolls out that many step sizes per call; the first of them that lowers
    the cost is taken, as one at a time, so the result is the same. One at a time otherwise (and by
    default): the first step size is accepted in most line searches.
    """
    best = np.inf
    model = problem.model
    many = getattr(model, "rollout_feedback_many", None)
    batch = int(getattr(model, "rollout_batch", 1)) if many is not None else 1
    for lo in range(0, len(alphas), batch):
        chunk = alphas[lo:lo + batch]
        if batch > 1:
            Xs, Us = many(X, U, k, K, chunk, problem.u_min, problem.u_max)
            trials = zip(chunk, Xs, Us)
        else:
            trials = [(chunk[0], *model.rollout_feedback(X, U, k, K, chunk[0], problem.u_min, problem.u_max))]
        for alpha, Xn, Un in trials:
            Jn = evaluate(problem, Xn, Un)
            if Jn < J:
                return True, Xn, Un, Jn, alpha
            best = min(best, Jn)
    return False, X, U, best, 0.0


def predict_gains(predictor, problem: Problem, X, k, K, p: int, budget_ms: float):
    """Fill k[:T-p], K[:T-p] from the predictor; raise PredictorError on any failure of it."""
    T, m = k.shape
    n = X.shape[1]
    prompt = gains_to_tokens(k[T - p:], K[T - p:])
    start = time.perf_counter()
    try:
        tokens = predictor.predict(X - problem.Xref, prompt)
    except PredictorError:
        raise
    except Exception as exc:  # a backend may fail in any way; the exact pass is the safety net
        raise PredictorError(f"{type(exc).__name__}: {exc}") from exc
    elapsed = (time.perf_counter() - start) * 1e3
    if budget_ms and elapsed > budget_ms:
        raise PredictorError(f"prediction took {elapsed:.2f} ms, over the {budget_ms:.2f} ms budget")
    tokens = np.asarray(tokens, dtype=np.float64)
    if tokens.shape != (T - p, m * (1 + n)):
        raise PredictorError(f"predictor returned shape {tokens.shape}, expected {(T - p, m * (1 + n))}")
    if not np.all(np.isfinite(tokens)):
        raise PredictorError("predictor returned non-finite gains")
    k[:T - p], K[:T - p] = tokens_to_gains(tokens, m, n)


def regularized_backward(problem: Problem, A, B, X, U, reg: Regularization, k, K) -> tuple[bool, float]:
    """The full backward pass into k, K, raising ``reg.mu`` until it is positive definite.

    Returns (ok, expected decrease dV1 + dV2); ok is False if the pass is not positive definite
    even at ``mu_max``."""
    ok, dV1, dV2, _, _ = backward(problem, A, B, X, U, reg.mu, 0, k, K)
    while not ok and not reg.at_max:
        reg.increase()
        ok, dV1, dV2, _, _ = backward(problem, A, B, X, U, reg.mu, 0, k, K)
    return ok, dV1 + dV2


def unimproved(settings: SolverSettings, X, U, J: float, expected: float, best: float) -> Step | None:
    """The step after a line search that lowered nothing: the plan kept as optimal (``at_optimum``)
    when the backward pass expected no decrease worth the stopping test and the best trial changed
    the cost by at most ``tolerance_abs``, else None. At the optimum rounding decides whether a
    trial lowers the cost, and that must not cost more passes (or, for exact iLQR, raise ``mu``
    to its maximum)."""
    if settings.converged(expected, J) and abs(best - J) <= settings.tolerance_abs:
        return Step(X, U, J, at_optimum=True)
    return None


def exact_step(problem: Problem, jac: Jacobians, X, U, J: float, reg: Regularization, k, K,
               settings: SolverSettings, timer: PhaseTimer, on_backward=None) -> Step | None:
    """One iteration of exact iLQR; None when no step size lowers the cost, or the backward
    pass is not positive definite even with ``mu`` raised to ``mu_max``."""
    with timer.phase("linearize"):
        jac.cover(X, U, jac.T)
    with timer.phase("backward"):
        ok, expected = regularized_backward(problem, jac.A, jac.B, X, U, reg, k, K)
    if not ok:
        return None
    if on_backward is not None:
        on_backward(X, U, k, K)
    with timer.phase("forward"):
        accepted, Xn, Un, Jn, _ = forward_pass(problem, X, U, k, K, J, settings.alphas)
    return Step(Xn, Un, Jn) if accepted else unimproved(settings, X, U, J, expected, Jn)


def exact_gains(problem: Problem, X, U, mu: float, settings: SolverSettings):
    """The gains (k, K) of the exact full backward pass at (X, U), computed beside a solve: its own
    linearization and regularization (raised from ``mu`` as ``exact_step`` raises it), none of the
    solve's state touched. None when the pass is not positive definite even at ``mu_max``."""
    T, m = U.shape
    A, B = problem.model.linearize(X[:T], U)
    k, K = np.zeros((T, m)), np.zeros((T, m, X.shape[1]))
    reg = Regularization(settings)
    reg.mu = mu
    return (k, K) if regularized_backward(problem, A, B, X, U, reg, k, K)[0] else None


def recycled_step(problem: Problem, jac: Jacobians, X, U, J: float, reg: Regularization, k, K,
                  settings: SolverSettings, timer: PhaseTimer, check: bool = False) -> Step | None:
    """The full backward pass on the newest derivatives of each step (``Jacobians.known``), no new
    linearization; None when there are none, the pass is not positive definite, or no step size of
    at least ``tf_min_alpha`` lowers the cost (a tiny step of a stale model must not end a solve).
    ``check``: when the pass expects no decrease worth the stopping test, the plan is kept as
    optimal (``at_optimum``, ``checked``) without a forward pass."""
    if not jac.known:
        return None
    with timer.phase("backward"):
        ok, dV1, dV2, _, _ = backward(problem, jac.A, jac.B, X, U, reg.mu, 0, k, K)
    if not ok:
        return None
    if check and settings.converged(dV1 + dV2, J):
        return Step(X, U, J, at_optimum=True, checked=True)
    with timer.phase("forward"):
        accepted, Xn, Un, Jn, _ = forward_pass(problem, X, U, k, K, J, settings.tf_alphas)
    return Step(Xn, Un, Jn) if accepted else unimproved(settings, X, U, J, dV1 + dV2, Jn)


def tf_step(problem: Problem, jac: Jacobians, X, U, J: float, reg: Regularization, k, K, predictor,
            settings: SolverSettings, timer: PhaseTimer) -> Step | Fallback:
    """One iteration of iLQR-TF: the exact prompt, the predicted rest, the forward pass."""
    p = settings.prompt_len
    with timer.phase("linearize"):
        jac.cover(X, U, p)
    with timer.phase("backward"):
        ok, expected = partial_backward_pass(problem, jac.A, jac.B, X, U, p, reg.mu, k, K)
    if not ok:
        return Fallback("the partial backward pass was not positive definite")
    # Where the warm start is still off-optimal the tail shows it, so a predicted step may
    # only end the solve when the tail is converged too.
    tail_converged = settings.converged(expected, J)
    with timer.phase("predict"):
        try:
            predict_gains(predictor, problem, X, k, K, p, settings.predictor_budget_ms)
        except PredictorError as exc:
            return Fallback(str(exc))
    with timer.phase("forward"):
        accepted, Xn, Un, Jn, _ = forward_pass(problem, X, U, k, K, J, settings.tf_alphas)
    if accepted:
        return Step(Xn, Un, Jn, tail_converged=tail_converged)
    # At the optimum the predicted step ends the solve (the paper's |J_new - J| < eps) instead of
    # paying for an exact pass that could not do better; the exact tail's test stands for the whole.
    at_optimum = unimproved(settings, X, U, J, expected, Jn)
    if at_optimum is not None:
        return at_optimum
    return Fallback(f"no step size >= {settings.tf_min_alpha} lowered the cost with the predicted gains")


def choose_steps(s: SolveState, it: int) -> tuple[StepKind, ...]:
    """The steps iteration ``it`` tries, in order, until one is taken; the exact step comes last.

    After ``tf_max_predicted`` predicted iterations the solve predicts no more (counted as a fallback)."""
    settings, result = s.settings, s.result
    if s.predicting and result.predicted_iterations >= settings.tf_max_predicted:
        s.predicting = False
        result.fallbacks += 1
        result.fallback_reasons.append(f"not converged after {settings.tf_max_predicted} predicted iterations; "
                                       "finishing with exact iLQR")
    first = ()
    if s.confirming:
        first = (StepKind.CONFIRM,)
    elif s.chording and it < settings.recycle_steps:
        first = (StepKind.CHORD,)
    if not (s.predicting and it >= s.exact_first):
        return first + (StepKind.EXACT,)
    # The recycled pass answers a rejected prediction, unless it failed a moment ago on the same derivatives
    # (only the prompt's are newer).
    recycled = (StepKind.RECYCLED,) if settings.tf_recycle and not first else ()
    return first + (StepKind.PREDICTED,) + recycled + (StepKind.EXACT,)


def take_step(s: SolveState, kind: StepKind, it: int) -> Step | None:
    """One kind of step from the nominal trajectory, or None when it gives none; counts what the
    result reports of it (predicted iterations, fallbacks and their reasons, recycled answers)."""
    settings, result = s.settings, s.result
    at = (s.problem, s.jac, s.X, s.U, s.J, s.reg, s.k, s.K)
    if kind is StepKind.EXACT:
        return exact_step(*at, settings, s.timer, s.on_backward)
    if kind is StepKind.PREDICTED:
        step = tf_step(*at, s.predictor, settings, s.timer)
        if isinstance(step, Fallback):
            result.fallbacks += 1
            result.fallback_reasons.append(step.reason)
            return None
        result.predicted_iterations += 1
        return step
    if kind is StepKind.RECYCLED:
        step = recycled_step(*at, settings, s.timer)
        result.recycled_fallbacks += step is not None
        return step
    # A chord step after a taken one (recycle_check), like a predicted stop (tf_confirm), first asks the
    # backward pass: when it expects no decrease worth the stopping test, no forward pass runs.
    check = kind is StepKind.CONFIRM or (it > 0 and settings.recycle_check)
    step = recycled_step(*at, settings, s.timer, check=check)
    if kind is StepKind.CHORD:
        s.chording = step is not None
        result.recycled_first = result.recycled_first or (it == 0 and step is not None)
    return step


def confirms(s: SolveState, kind: StepKind) -> bool:
    """A step of this kind may end the solve only after the recycled pass agrees (``tf_confirm``): a
    predicted step may have stalled short of the optimum (the exact tail says nothing of the front)."""
    return kind is StepKind.PREDICTED and s.settings.tf_confirm and s.jac.known


def stop_reason(s: SolveState, kind: StepKind, step: Step | None) -> StopReason | None:
    """Why the solve ends with this iteration's step (taken by ``kind``, None when none was); None: it goes on."""
    if step is None:
        return StopReason.NO_DESCENT if s.reg.at_max else None
    if step.checked:
        return StopReason.CONFIRMED if kind is StepKind.CONFIRM else StopReason.CHECKED
    if confirms(s, kind):
        return None
    if step.at_optimum:
        return StopReason.AT_OPTIMUM
    if s.settings.converged(s.J - step.J, step.J) and step.tail_converged:
        return StopReason.CONVERGED
    return None


def advance(s: SolveState, kind: StepKind, step: Step | None) -> None:
    """The state the next iteration starts from: the step taken, or without one a raised ``mu``.

    A step that ends the solve at the optimum or on a check is the plan itself (``Step(X, U, J)``)."""
    if step is None:
        s.reg.increase()
        s.confirming = False
        return
    s.confirming = confirms(s, kind) and s.settings.converged(s.J - step.J, step.J) and step.tail_converged
    s.X, s.U, s.J = step.X, step.U, step.J
    s.jac.invalidate()
    s.reg.decrease()


def over_budget(budget_ms: float, elapsed_s: float, iterations: int) -> bool:
    """Would one more iteration, at the mean pace of the ``iterations`` so far, end after ``budget_ms``?"""
    return budget_ms > 0 and elapsed_s * 1e3 * (iterations + 1) / iterations > budget_ms


def solve(problem: Problem, x0: np.ndarray, U0: np.ndarray, settings: SolverSettings,
          predictor=None, on_backward=None, exact_first: int = 0, prior=None,
          recycled_first: bool = False, on_iteration=None, X0=None) -> ILQRResult:
    """Run iLQR (``predictor is None`` or ``settings.solver == 'ilqr'``) or iLQR-TF from (x0, U0).

    ``exact_first``: with iLQR-TF, the first ``exact_first`` iterations are exact (a partial
    refresh, see ``SolverSettings.tf_refresh_iterations``); they count as no fallback.

    ``on_backward(X, U, k, K)``, if given, sees every exact full backward pass
    (the nominal trajectory and the gains it produced): the data collector's hook.

    ``on_iteration(problem, X, U, mu)``, if given, sees the nominal trajectory every iteration
    starts from and the regularization it starts with, predicted or exact (the collector labels
    the states iLQR-TF visits with ``exact_gains`` there); it must leave them unchanged.

    ``prior``: (A, B) of an earlier solve for this horizon (``ILQRResult.jacobians.shifted``), which
    the recycled step may use after a rejected prediction, and, with ``recycled_first``, the chord
    steps that begin the solve (either solver; ``settings.recycle_steps`` of them at most). Otherwise
    exact iLQR never uses it.

    ``X0``: the rollout of U0 from x0, when the caller already has it.
    """
    T, m = U0.shape
    started = time.perf_counter()
    timer = PhaseTimer()
    with timer.phase("forward"):
        U = np.ascontiguousarray(U0, dtype=np.float64).copy()
        X = problem.model.rollout(x0, U) if X0 is None else np.array(X0, dtype=np.float64)
        J = evaluate(problem, X, U)
    predicting = predictor is not None and settings.solver == "ilqr_tf"
    jac = Jacobians(problem.model, T, prior if predicting or recycled_first else None)
    k, K = np.zeros((T, m)), np.zeros((T, m, x0.shape[0]))
    result = ILQRResult(X, U, k, K, J, J, 0, False, StopReason.MAX_ITERATIONS, timings_ms=timer.ms, jacobians=jac)
    s = SolveState(problem, settings, timer, predictor, on_backward, exact_first, result, X, U, J, k, K, jac,
                   Regularization(settings), predicting, chording=recycled_first)
    for it in range(settings.max_iterations):
        if it and over_budget(settings.time_budget_ms, time.perf_counter() - started, it):
            result.reason = StopReason.TIME_BUDGET
            break
        if on_iteration is not None:
            on_iteration(problem, s.X, s.U, s.reg.mu)
        for kind in choose_steps(s, it):
            step = take_step(s, kind, it)
            if step is not None:
                break
        reason = stop_reason(s, kind, step)
        advance(s, kind, step)
        # A check that ends the solve (no step was taken; its backward pass is in the solve's time) is no iteration.
        result.iterations = it if step is not None and step.checked else it + 1
        if reason is not None:
            result.reason, result.converged = reason, reason.converged
            break
    result.X, result.U, result.k, result.K, result.cost = s.X, s.U, k, K, s.J
    return result
