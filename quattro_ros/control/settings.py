"""Solver and controller settings: one validated dataclass, named like the ROS parameters."""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

from ..systems.base import InputError

SOLVERS = ("ilqr", "ilqr_tf")
TERMINAL_COSTS = ("lqr", "paper")
# The settings that count something (iterations, solves, steps), with the least value each may take.
COUNTS = (("max_iterations", 1), ("tf_max_predicted", 1), ("tf_refresh_every", 0), ("tf_refresh_iterations", 0),
          ("recycle_every", 0), ("recycle_steps", 1))


@dataclass
class SolverSettings:
    """Everything that shapes one MPC solve.

    Iterations stop once |J_new - J| <= max(tolerance * |J|, tolerance_abs): the
    paper's absolute test (``tolerance_abs``, in cost units), with a relative one
    (``tolerance``) for large costs. Near the goal the cost tends to zero and a
    purely relative test would demand ever more exact steps of the solver.
    ``prompt_len`` is the number of final steps whose gains come from the exact
    partial backward pass when ``solver == "ilqr_tf"``; the predictor gives the rest.
    ``terminal_cost`` is ``lqr`` (the infinite-horizon LQR cost-to-go at the goal,
    from the discrete Riccati equation: the short horizon then behaves like the
    infinite one and the cart-pole settles in about 2 s instead of ringing for
    10) or ``paper`` (the paper's Qf, kept for reproduction).
    ``tf_min_alpha``: predicted gains are accepted only with a step size at least
    this large; a prediction that needs a tinier step is a poor one, and the
    exact pass does better with that iteration.
    ``tf_max_predicted``: after this many predicted iterations in one solve without
    convergence, the rest of the solve runs exact iLQR. Predictions are worst
    far from the data (a cold start, a large disturbance), and there a few exact
    Newton-like steps converge where many small predicted ones would not.
    ``tf_refresh_every``: with iLQR-TF, every N-th MPC solve runs exact iLQR (0:
    never). Within a solve every accepted step lowers the cost, but a weak
    predictor can stall short of the optimum and still pass the stopping test;
    an exact solve now and then pulls the warm start back onto the optimum, and
    the predicted steps that follow can only lower its cost.
    ``tf_refresh_iterations``: how much of a refresh solve is exact: 0 the whole solve, k > 0
    only its first k iterations (then predicted iterations resume). With expensive
    derivatives a whole exact solve costs as much as several predicted ones; one exact
    iteration already moves the warm start to the exact step's cost.
    ``tf_recycle``: after a rejected prediction, first try the full backward pass on the
    newest derivatives already at hand (earlier iterations' and solves', shifted), and
    linearize the whole horizon only if that step fails too (``ilqr.recycled_step``).
    ``recycle_every``: every N-th MPC solve (0: never) begins with that same full backward pass
    on the last solve's derivatives, shifted by the elapsed steps, instead of a linearization;
    if no step size of at least ``tf_min_alpha`` takes it, the iteration linearizes as usual.
    With iLQR-TF, a solve with nothing to recycle (the first, or the first after the warm start
    was dropped) begins with one exact iteration, so that the next has every step's derivatives.
    For either solver: with costly derivatives (MuJoCo finite differences) consecutive MPC
    problems differ little, and a solve that recycles costs one backward and one forward pass.
    ``recycle_steps``: how many iterations of a recycling solve may run on those derivatives
    (chord steps, ``ilqr.StepKind.CHORD``: each a full backward pass on the same derivatives
    along the new trajectory, and a forward pass); the first that is not taken, or the
    ``recycle_steps``-th, hands over to the solver's usual iteration. A second chord step is what
    a solve whose first step fell just short of the stopping test needs, at a fraction of a
    linearization.
    ``recycle_check``: each of those steps after the first begins with its backward pass alone, and
    when that pass expects no decrease worth the stopping test the solve ends there, without the
    forward pass (the line search would find nothing worth a step; it is most of a chord step's time).
    ``tf_confirm``: a predicted step that passes the stopping test ends the solve only if the
    full backward pass on the derivatives at hand (``ilqr.recycled_step``, nothing linearized)
    expects no decrease worth the test either (then no forward pass runs); otherwise its step is
    taken and the solve goes on. On by default: off, a predictor that stalls short of the optimum can end a
    solve there (what ``tf_refresh_every`` repairs only later, at the price of exact solves).
    ``predictor_budget_ms`` bounds one prediction: a slower one is discarded and
    the exact backward pass runs for that iteration (0 disables the budget).
    ``time_budget_ms`` bounds a solve in wall time, as a real-time controller must: after
    the first iteration (which always runs), the next one starts only if, at the mean pace of
    those so far, it would end within the budget (0 = no budget: ``max_iterations`` alone).
    A solve that stops there answers with its best plan so far; the next solve goes on from it.
    """

    horizon: int = 30
    solver: str = "ilqr"
    prompt_len: int = 5
    max_iterations: int = 10
    tolerance: float = 1e-4
    tolerance_abs: float = 1e-5
    mu_init: float = 1e-6
    mu_min: float = 1e-8
    mu_max: float = 1e8
    mu_factor: float = 10.0
    line_search_steps: int = 10
    predictor_budget_ms: float = 0.0
    time_budget_ms: float = 0.0
    terminal_cost: str = "lqr"
    tf_min_alpha: float = 0.25
    tf_max_predicted: int = 3
    tf_refresh_every: int = 5
    tf_refresh_iterations: int = 0
    tf_recycle: bool = True
    recycle_every: int = 0
    recycle_steps: int = 1
    tf_confirm: bool = True
    recycle_check: bool = True
    alphas: tuple = field(init=False, repr=False)

    def converged(self, dJ: float, J: float) -> bool:
        """The stopping test on a cost change dJ at cost J."""
        return abs(dJ) <= max(self.tolerance * abs(J), self.tolerance_abs)

    @property
    def tf_alphas(self) -> tuple:
        """The step sizes tried with predicted gains."""
        return tuple(a for a in self.alphas if a >= self.tf_min_alpha) or self.alphas[:1]

    def __post_init__(self):
        self.validate()

    def validate(self) -> "SolverSettings":
        if not isinstance(self.horizon, int) or self.horizon < 2:
            raise InputError(f"horizon must be an integer >= 2, got {self.horizon!r}")
        if self.solver not in SOLVERS:
            raise InputError(f"solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}")
        if not isinstance(self.prompt_len, int) or not 1 <= self.prompt_len < self.horizon:
            raise InputError(f"prompt_len must be an integer in [1, horizon - 1] = [1, {self.horizon - 1}], "
                             f"got {self.prompt_len!r}")
        if self.terminal_cost not in TERMINAL_COSTS:
            raise InputError(f"terminal_cost must be one of {', '.join(TERMINAL_COSTS)}, got {self.terminal_cost!r}")
        for name, least in COUNTS:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < least:
                raise InputError(f"{name} must be an integer >= {least}, got {value!r}")
        if not self.tolerance > 0:
            raise InputError(f"tolerance must be > 0, got {self.tolerance!r}")
        if not self.tolerance_abs >= 0:
            raise InputError(f"tolerance_abs must be >= 0, got {self.tolerance_abs!r}")
        if not 1 <= self.line_search_steps <= 30:
            raise InputError(f"line_search_steps must be in [1, 30], got {self.line_search_steps!r}")
        if not (0 < self.mu_min <= self.mu_init <= self.mu_max and self.mu_factor > 1):
            raise InputError("regularization needs 0 < mu_min <= mu_init <= mu_max and mu_factor > 1")
        for name in ("predictor_budget_ms", "time_budget_ms"):
            if not getattr(self, name) >= 0:
                raise InputError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("tf_recycle", "tf_confirm", "recycle_check"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if not 0 < self.tf_min_alpha <= 1:
            raise InputError(f"tf_min_alpha must be in (0, 1], got {self.tf_min_alpha!r}")
        self.alphas = tuple(0.5 ** i for i in range(self.line_search_steps))
        return self

    def replace(self, **changes) -> "SolverSettings":
        known = {f.name for f in fields(self) if f.init}
        unknown = set(changes) - known
        if unknown:
            raise InputError(f"unknown solver settings: {', '.join(sorted(unknown))}")
        values = {k: v for k, v in asdict(self).items() if k in known}
        values.update(changes)
        return SolverSettings(**values)
