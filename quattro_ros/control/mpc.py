"""Receding-horizon MPC around iLQR / iLQR-TF.

Each ``solve(x, t)`` samples the reference over the horizon, warm-starts
from the previous plan shifted by the model steps that have elapsed, runs the
solver and keeps the plan; the caller applies ``report.u`` until the next solve.

A plan is a good start only when its solve finished. With no plan (the first
solve, after a reset or a gap) or after a solve that stopped unconverged
(``max_iterations``), the solve starts from whichever is cheaper: that start,
or the LQR fallback's own plan, the system's LQR (``System.lqr_cost``) rolled
out from x along the reference. Short solves in a fast loop otherwise keep
refining an unfinished plan that the plant has left behind: on the quadrotor's
realtime figure-eight with MuJoCo derivatives and one iteration per solve, such
plans grew to 100-1000x the LQR plan's cost, and the vehicle fell. With iLQR-TF a
solve from the LQR plan runs exact iLQR: the predictor did not learn from such nominals.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..systems.base import DynamicsModel, InputError, System
from . import ilqr
from .lqr import LQRController, lqr_terminal_cost
from .reference import ConstantReference
from .settings import SolverSettings


@dataclass
class SolveReport:
    """What one MPC solve did; ``timings_ms`` has the phases of ``ilqr.PHASES``.

    ``solver`` and ``backend`` are what ran: a periodic exact refresh of iLQR-TF
    (``refresh``) reports ``ilqr`` and no backend; a partial one (``tf_refresh_iterations`` > 0)
    reports ``ilqr_tf``.
    """

    u: np.ndarray
    X: np.ndarray
    U: np.ndarray
    Xref: np.ndarray
    cost: float
    iterations: int
    converged: bool
    reason: ilqr.StopReason
    solver: str
    fallbacks: int
    recycled_fallbacks: int     # rejected predictions the recycled step answered (no exact iteration)
    recycled_first: bool
    lqr_start: bool       # the solve started from the LQR plan, not from the warm start
    predicted_iterations: int
    fallback_reasons: list
    timings_ms: dict
    solve_ms: float
    backend: str = "none"
    refresh: bool = False


class MPCController:
    def __init__(self, system: System, model: DynamicsModel, settings: SolverSettings, predictor=None,
                 reference=None, extra_cost=None):
        """``extra_cost``: further state costs of every solve (``ilqr.StateCost``: a task robot's
        residuals on its sensors), or None."""
        if (model.n, model.m) != (system.n, system.m):
            raise InputError(f"model sizes (n={model.n}, m={model.m}) do not match {system.name} "
                             f"(n={system.n}, m={system.m})")
        self.system, self.model = system, model
        self.settings = None
        self.predictor = predictor
        self.extra_cost = extra_cost
        self.reference = reference or ConstantReference(system.x_goal)
        self._lqr = LQRController(model, system.lqr_cost, system.x_goal, system.u_goal, system.u_min, system.u_max)
        self._costs = {"paper": system.cost}
        self.set_settings(settings)
        self.reset()

    # -- configuration that may change while running ------------------------------------------
    def set_predictor(self, predictor) -> None:
        """Swap the gain predictor; takes effect at the next solve."""
        self.predictor = predictor

    def set_settings(self, settings: SolverSettings) -> None:
        """Apply new settings at the next solve (a new horizon drops the warm start)."""
        settings.validate()
        if settings.terminal_cost not in self._costs:
            self._costs[settings.terminal_cost] = lqr_terminal_cost(self.model, self.system.cost,
                                                                    self.system.x_goal, self.system.u_goal)
        if getattr(self, "settings", None) is not None and settings.horizon != self.settings.horizon:
            self.reset()
        self.settings = settings
        self.cost = self._costs[settings.terminal_cost]

    def set_reference(self, reference) -> None:
        self.reference = reference

    def reset(self) -> None:
        """Forget the warm start (call after the plant was reset)."""
        self._U = None
        self._t = None
        self._jacobians = None     # the last solve's derivatives: recycled after a rejected prediction
        self._finished = False     # the last solve converged: its plan is a start worth keeping
        self._solves = 0

    # -- solving ---------------------------------------------------------------------------------
    def _shift(self, t: float) -> int | None:
        """Model steps since the last solve, or None when its plan does not reach time t."""
        T = self.settings.horizon
        if self._U is None or self._U.shape[0] != T:
            return None
        shift = int(round((t - self._t) / self.system.dt))
        return shift if 0 <= shift < T else None

    def warm_start(self, t: float) -> np.ndarray:
        """The initial guess a solve at time t starts from: the last plan shifted by the elapsed steps."""
        shift = self._shift(t)
        if shift is None:
            return np.tile(self.system.u_goal, (self.settings.horizon, 1))
        return ilqr.shift_steps(self._U, shift)

    def lqr_plan(self, x: np.ndarray, Xref: np.ndarray):
        """The LQR fallback, u = clip(u_goal - K (x - x_ref)), rolled out from x along Xref: X [T+1, n], U [T, m]."""
        T, (m, n) = self.settings.horizon, self._lqr.K.shape
        Xbar = Xref[:T + 1].copy()
        Xbar[0] = x
        k = np.zeros((T, m))
        k[0] = -self._lqr.K @ (x - Xref[0])     # the rollout's feedback acts on x - Xbar: zero at step 0
        K = np.broadcast_to(-self._lqr.K, (T, m, n)).copy()
        return self.model.rollout_feedback(Xbar, np.tile(self.system.u_goal, (T, 1)), k, K, 1.0,
                                           self.system.u_min, self.system.u_max)

    def _start(self, problem: ilqr.Problem, x: np.ndarray, U0: np.ndarray):
        """(inputs, their rollout, whether they are the LQR plan): the cheaper of U0 and the LQR plan."""
        X_lqr, U_lqr = self.lqr_plan(x, problem.Xref)
        X0 = problem.model.rollout(x, U0)
        if ilqr.evaluate(problem, X_lqr, U_lqr) < ilqr.evaluate(problem, X0, U0):
            return U_lqr, X_lqr, True
        return U0, X0, False

    def solve(self, x, t: float = 0.0, on_backward=None, on_iteration=None) -> SolveReport:
        """One MPC step from state x at time t; ``on_backward`` and ``on_iteration`` are passed to
        ``ilqr.solve``."""
        x = self.system.check_state(x)
        s, T = self.settings, self.settings.horizon
        start = time.perf_counter()
        Xref = np.ascontiguousarray(self.reference.sample(t, self.system.dt, T + 1), dtype=np.float64)
        problem = ilqr.Problem(self.model, self.cost, Xref, np.tile(self.system.u_goal, (T, 1)),
                               self.system.u_min, self.system.u_max, self.extra_cost)
        predictor = self.predictor if s.solver == "ilqr_tf" else None
        self._solves += 1
        refresh = predictor is not None and s.tf_refresh_every > 0 and self._solves % s.tf_refresh_every == 0
        exact_first = 0
        if refresh and s.tf_refresh_iterations > 0:
            exact_first = s.tf_refresh_iterations      # a partial refresh: exact first, then predicted
        elif refresh:
            predictor = None
        recycle = s.recycle_every > 0 and self._solves % s.recycle_every == 0
        shift = self._shift(t)
        U0, X0, lqr_start = self.warm_start(t), None, False
        if shift is None or not self._finished:
            U0, X0, lqr_start = self._start(problem, x, U0)
        if lqr_start and predictor is not None:
            # The shipped models learned from iLQR's own nominals, before this start existed: predicted
            # steps from the LQR plan stall short of the optimum and pass the stopping test (quadrotor:
            # plans 15 % above exact iLQR's, closed loop up to +4.5 %). Exact iLQR solves from it, as a
            # refresh does.
            predictor, exact_first = None, 0
        prior = None          # the last solve's derivatives, shifted: copied only for a solve that may use them
        if (predictor is not None or recycle) and self._jacobians is not None and shift is not None:
            prior = self._jacobians.shifted(shift)
        recycle = recycle and prior is not None
        if predictor is not None and s.recycle_every > 0 and prior is None:
            # Predicted iterations linearize the prompt only, so without one exact iteration after a
            # reset (or a gap) no later solve would have the whole horizon's derivatives to recycle.
            exact_first = max(exact_first, 1)
        res = ilqr.solve(problem, x, U0, s, predictor, on_backward, exact_first, prior,
                         recycled_first=recycle, on_iteration=on_iteration, X0=X0)
        solve_ms = (time.perf_counter() - start) * 1e3
        self._U, self._t, self._jacobians, self._finished = res.U, t, res.jacobians, res.converged
        return SolveReport(
            u=res.U[0].copy(), X=res.X, U=res.U, Xref=Xref, cost=float(res.cost), iterations=res.iterations,
            converged=res.converged, reason=res.reason, solver="ilqr_tf" if predictor is not None else "ilqr",
            fallbacks=res.fallbacks, recycled_fallbacks=res.recycled_fallbacks, recycled_first=res.recycled_first,
            lqr_start=lqr_start,
            predicted_iterations=res.predicted_iterations,
            fallback_reasons=res.fallback_reasons, timings_ms=dict(res.timings_ms), solve_ms=solve_ms,
            backend=getattr(predictor, "name", "none") if predictor is not None else "none", refresh=refresh)

    def warmup(self) -> float:
        """Run one throw-away solve so numba compilation never lands on a real control step."""
        start = time.perf_counter()
        saved = (self._U, self._t, self._jacobians, self._finished, self._solves)
        self.solve(self.system.x_goal + 1e-3, 0.0)
        self._U, self._t, self._jacobians, self._finished, self._solves = saved
        return time.perf_counter() - start
