"""Receding-horizon MPC around iLQR / iLQR-TF.

Each ``solve(x, t)`` samples the reference over the horizon, warm-starts
from the previous plan shifted by the model steps that have elapsed, runs the
solver and keeps the plan; the caller applies ``report.u`` until the next solve.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..systems.base import DynamicsModel, InputError, System
from . import ilqr
from .lqr import lqr_terminal_cost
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
    reason: str
    solver: str
    fallbacks: int
    recycled_steps: int
    recycled_first: bool
    predicted_iterations: int
    fallback_reasons: list
    timings_ms: dict
    solve_ms: float
    backend: str = "none"
    refresh: bool = False


class MPCController:
    def __init__(self, system: System, model: DynamicsModel, settings: SolverSettings, predictor=None,
                 reference=None):
        if (model.n, model.m) != (system.n, system.m):
            raise InputError(f"model sizes (n={model.n}, m={model.m}) do not match {system.name} "
                             f"(n={system.n}, m={system.m})")
        self.system, self.model = system, model
        self.settings = None
        self.predictor = predictor
        self.reference = reference or ConstantReference(system.x_goal)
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

    def solve(self, x, t: float = 0.0, on_backward=None, on_iteration=None) -> SolveReport:
        """One MPC step from state x at time t; ``on_backward`` and ``on_iteration`` are passed to
        ``ilqr.solve``."""
        x = self.system.check_state(x)
        s, T = self.settings, self.settings.horizon
        start = time.perf_counter()
        Xref = np.ascontiguousarray(self.reference.sample(t, self.system.dt, T + 1), dtype=np.float64)
        problem = ilqr.Problem(self.model, self.cost, Xref, np.tile(self.system.u_goal, (T, 1)),
                               self.system.u_min, self.system.u_max)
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
        prior = None          # the last solve's derivatives, shifted: copied only for a solve that may use them
        if (predictor is not None or recycle) and self._jacobians is not None and shift is not None:
            prior = self._jacobians.shifted(shift)
        recycle = recycle and prior is not None
        if predictor is not None and s.recycle_every > 0 and prior is None:
            # Predicted iterations linearize the prompt only, so without one exact iteration after a
            # reset (or a gap) no later solve would have the whole horizon's derivatives to recycle.
            exact_first = max(exact_first, 1)
        res = ilqr.solve(problem, x, self.warm_start(t), s, predictor, on_backward, exact_first, prior,
                         recycled_first=recycle, on_iteration=on_iteration)
        solve_ms = (time.perf_counter() - start) * 1e3
        self._U, self._t, self._jacobians = res.U, t, res.jacobians
        return SolveReport(
            u=res.U[0].copy(), X=res.X, U=res.U, Xref=Xref, cost=float(res.cost), iterations=res.iterations,
            converged=res.converged, reason=res.reason, solver="ilqr_tf" if predictor is not None else "ilqr",
            fallbacks=res.fallbacks, recycled_steps=res.recycled_steps, recycled_first=res.recycled_first,
            predicted_iterations=res.predicted_iterations,
            fallback_reasons=res.fallback_reasons, timings_ms=dict(res.timings_ms), solve_ms=solve_ms,
            backend=getattr(predictor, "name", "none") if predictor is not None else "none", refresh=refresh)

    def warmup(self) -> float:
        """Run one throw-away solve so numba compilation never lands on a real control step."""
        start = time.perf_counter()
        saved = (self._U, self._t, self._jacobians, self._solves)
        self.solve(self.system.x_goal + 1e-3, 0.0)
        self._U, self._t, self._jacobians, self._solves = saved
        return time.perf_counter() - start
