"""iLQR and iLQR-TF: the solver, stage by stage.

Problem: minimize over U [T, m]

    J(U) = sum_t 1/2 |x_t - r_t|^2_Q + 1/2 |u_t - u_ref,t|^2_R + 1/2 |x_T - r_T|^2_Qf
    s.t.   x_{t+1} = f(x_t, u_t),  u_min <= u_t <= u_max,  x_0 given.

Shapes: x [n], X [T+1, n], U [T, m], k [T, m], K [T, m, n], A [T, n, n], B [T, n, m].

One iteration of exact iLQR: ``linearize`` the dynamics along (X, U), run the
``backward_pass`` (cost expansion, Riccati recursion, gains), then the
``forward_pass``: closed-loop rollouts with step sizes alpha = 1, 1/2, 1/4, ...
until the cost drops (a NaN cost counts as +inf, so a bad step is never taken).

One iteration of iLQR-TF (paper Section III.D): linearize only the last
``p`` steps, run the ``partial_backward_pass`` there (the exact "prompt"
gains), let the predictor fill in the gains of steps 0..T-p-1, concatenate,
then the same forward pass. If the prediction fails (raises, is non-finite,
has the wrong shape, is over its time budget) or no step size lowers the cost,
that iteration falls back to the exact backward pass and counts a fallback.

``solve`` stops when the cost change passes ``SolverSettings.converged``
(after an iLQR-TF step, only if the exact prompt's expected decrease passes
it too: a prediction that moves the front of the horizon too little must not
end a solve whose tail still shows a gap), after
``max_iterations``, or when regularization exceeds ``mu_max`` without an
accepted step.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..systems.base import DynamicsModel, QuadraticCost
from .backward import backward_pass, trajectory_cost
from .predictor import PredictorError, gains_to_tokens, tokens_to_gains
from .settings import SolverSettings

PHASES = ("linearize", "backward", "predict", "forward")


@dataclass
class Problem:
    """A horizon's worth of optimal control: model, cost, references and limits."""

    model: DynamicsModel
    cost: QuadraticCost
    Xref: np.ndarray  # [T+1, n]
    Uref: np.ndarray  # [T, m]
    u_min: np.ndarray  # [m]
    u_max: np.ndarray  # [m]

    @property
    def horizon(self) -> int:
        return self.Uref.shape[0]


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
    reason: str
    fallbacks: int = 0
    predicted_iterations: int = 0
    fallback_reasons: list = field(default_factory=list)
    timings_ms: dict = field(default_factory=lambda: {p: 0.0 for p in PHASES})

    @property
    def total_ms(self) -> float:
        return sum(self.timings_ms.values())


def evaluate(problem: Problem, X: np.ndarray, U: np.ndarray) -> float:
    c = problem.cost
    return trajectory_cost(X, U, problem.Xref, problem.Uref, c.Q, c.R, c.Qf)


def backward(problem: Problem, A, B, X, U, mu: float, t_stop: int, k, K):
    """Backward pass over steps t_stop..T-1; see ``control.backward.backward_pass``.

    Returns (ok, dV1, dV2, s, S), with the value function (s [n], S [n, n]) at t_stop.
    """
    n = X.shape[1]
    s, S = np.empty(n), np.empty((n, n))
    c = problem.cost
    ok, dV1, dV2 = backward_pass(A, B, X, U, problem.Xref, problem.Uref, c.Q, c.R, c.Qf,
                                 problem.u_min, problem.u_max, mu, t_stop, k, K, s, S)
    return ok, dV1, dV2, s, S


def partial_backward_pass(problem: Problem, X, U, p: int, mu: float = 0.0):
    """Exact gains of the last ``p`` steps and the value function at step T-p.

    Linearizes only those p steps. Returns (ok, k [p, m], K [p, m, n], s [n], S [n, n]).
    """
    T, m = U.shape
    n = X.shape[1]
    A = np.zeros((T, n, n))
    B = np.zeros((T, n, m))
    A[T - p:], B[T - p:] = problem.model.linearize(X[T - p:T], U[T - p:])
    k, K = np.zeros((T, m)), np.zeros((T, m, n))
    ok, _, _, s, S = backward(problem, A, B, X, U, mu, T - p, k, K)
    return ok, k[T - p:], K[T - p:], s, S


def forward_pass(problem: Problem, X, U, k, K, J: float, alphas):
    """Line search: the first alpha whose closed-loop rollout lowers the cost.

    Returns (accepted, X_new, U_new, J_new, alpha); when nothing is accepted,
    J_new is the lowest cost any trial reached (for the convergence test).
    """
    best = np.inf
    for alpha in alphas:
        Xn, Un = problem.model.rollout_feedback(X, U, k, K, alpha, problem.u_min, problem.u_max)
        Jn = evaluate(problem, Xn, Un)
        if Jn < J:
            return True, Xn, Un, Jn, alpha
        best = min(best, Jn)
    return False, X, U, best, 0.0


def predict_gains(predictor, problem: Problem, X, k, K, p: int, budget_ms: float):
    """Fill k[:T-p], K[:T-p] from the predictor; raise PredictorError on any failure."""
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


def solve(problem: Problem, x0: np.ndarray, U0: np.ndarray, settings: SolverSettings,
          predictor=None, on_backward=None) -> ILQRResult:
    """Run iLQR (``predictor is None`` or ``settings.solver == 'ilqr'``) or iLQR-TF from (x0, U0).

    ``on_backward(X, U, k, K)``, if given, sees every exact full backward pass
    (the nominal trajectory and the gains it produced): the data collector's hook.
    """
    model = problem.model
    T, m = U0.shape
    n = x0.shape[0]
    use_tf = predictor is not None and settings.solver == "ilqr_tf"
    p = settings.prompt_len
    timings = {ph: 0.0 for ph in PHASES}
    clock = time.perf_counter

    t0 = clock()
    U = np.ascontiguousarray(U0, dtype=np.float64).copy()
    X = model.rollout(x0, U)
    J = evaluate(problem, X, U)
    timings["forward"] += clock() - t0
    J_init = J
    A = np.empty((T, n, n))
    B = np.empty((T, n, m))
    k = np.zeros((T, m))
    K = np.zeros((T, m, n))
    mu = settings.mu_init
    have_A = 0  # A, B are valid for steps >= T - have_A along the current (X, U)
    result = ILQRResult(X, U, k, K, J, J_init, 0, False, "max_iterations", timings_ms=timings)

    for it in range(settings.max_iterations):
        result.iterations = it + 1
        accepted = False
        if use_tf and result.predicted_iterations >= settings.tf_max_predicted:
            use_tf = False
            result.fallbacks += 1
            result.fallback_reasons.append(f"not converged after {settings.tf_max_predicted} predicted iterations; "
                                           "finishing with exact iLQR")
        if use_tf:
            t0 = clock()
            if have_A < p:
                A[T - p:], B[T - p:] = model.linearize(X[T - p:T], U[T - p:])
                have_A = p
            t1 = clock()
            ok, dV1, dV2, _, _ = backward(problem, A, B, X, U, mu, T - p, k, K)
            # The exact prompt's own expected decrease: where the warm start is still
            # off-optimal the tail shows it, so a predicted step may only end the solve
            # when the tail is converged too.
            tail_converged = settings.converged(dV1 + dV2, J)
            t2 = clock()
            timings["linearize"] += t1 - t0
            timings["backward"] += t2 - t1
            t3 = None
            try:
                if not ok:
                    raise PredictorError("the partial backward pass was not positive definite")
                predict_gains(predictor, problem, X, k, K, p, settings.predictor_budget_ms)
                t3 = clock()
                timings["predict"] += t3 - t2
                accepted, Xn, Un, Jn, _ = forward_pass(problem, X, U, k, K, J, settings.tf_alphas)
                timings["forward"] += clock() - t3
                if not accepted and tail_converged and abs(Jn - J) <= settings.tolerance_abs:
                    # At the optimum no step lowers the cost. A predicted step that changes it by
                    # less than the absolute tolerance, with the exact tail converged too, ends the
                    # solve (the paper's |J_new - J| < eps) instead of paying for an exact pass
                    # that could not do better; the plan is kept as it is.
                    result.predicted_iterations += 1
                    result.converged = True
                    result.reason = "converged (predicted step within tolerance_abs)"
                    break
                if not accepted:
                    raise PredictorError(f"no step size >= {settings.tf_min_alpha} lowered the cost with the "
                                         "predicted gains")
                result.predicted_iterations += 1
                predicted = True
            except PredictorError as exc:
                if t3 is None:
                    timings["predict"] += clock() - t2
                result.fallbacks += 1
                result.fallback_reasons.append(str(exc))
        if not accepted:
            predicted = False
            t0 = clock()
            if have_A < T:
                A[:T - have_A], B[:T - have_A] = model.linearize(X[:T - have_A], U[:T - have_A])
                have_A = T
            t1 = clock()
            ok, dV1, dV2, _, _ = backward(problem, A, B, X, U, mu, 0, k, K)
            while not ok and mu < settings.mu_max:
                mu = min(mu * settings.mu_factor, settings.mu_max)
                ok, dV1, dV2, _, _ = backward(problem, A, B, X, U, mu, 0, k, K)
            t2 = clock()
            timings["linearize"] += t1 - t0
            timings["backward"] += t2 - t1
            if ok and on_backward is not None:
                on_backward(X, U, k, K)
                t2 = clock()
            if ok:
                accepted, Xn, Un, Jn, _ = forward_pass(problem, X, U, k, K, J, settings.alphas)
            timings["forward"] += clock() - t2
            if not accepted:
                if mu >= settings.mu_max:
                    result.reason = "no descent step (regularization at its maximum)"
                    break
                mu = min(mu * settings.mu_factor, settings.mu_max)
                continue
        # Accepted step: the derivatives along the old trajectory are stale.
        dJ = J - Jn
        X, U, J = Xn, Un, Jn
        have_A = 0
        mu = max(mu / settings.mu_factor, settings.mu_min)
        if settings.converged(dJ, J) and (not predicted or tail_converged):
            result.converged = True
            result.reason = "converged"
            break

    for ph in PHASES:
        timings[ph] *= 1e3
    result.X, result.U, result.k, result.K, result.cost = X, U, k, K, J
    return result
