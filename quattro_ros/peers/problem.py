"""The optimal-control problem every peer solves, read from our own MPC.

A peer gets the same horizon, dynamics parameters, dt, weights (the MPC's
terminal cost included: the LQR cost-to-go unless the settings say ``paper``),
input limits and reference as ``MPCController`` uses, and one solve per control
period through ``PeerController.solve(x, t)``, which mirrors ``MPCController.solve``:
sample the reference, warm-start from the previous solution shifted by the
elapsed model steps, solve, keep the solution.

Notation as in ``control.ilqr``: x [n], X [T+1, n], U [T, m].
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..control import ilqr
from ..control.mpc import MPCController
from ..systems.base import DynamicsModel, QuadraticCost, System


@dataclass
class OCP:
    """One MPC problem: system, our analytic model, the MPC's cost, reference and horizon."""

    system: System
    model: DynamicsModel
    cost: QuadraticCost
    reference: object
    horizon: int
    extra: object = None   # further state costs (``ilqr.StateCost``: a task robot's residuals), or None

    @classmethod
    def from_mpc(cls, mpc: MPCController) -> "OCP":
        return cls(mpc.system, mpc.model, mpc.cost, mpc.reference, mpc.settings.horizon, mpc.extra_cost)

    @property
    def dt(self) -> float:
        return self.system.dt

    @property
    def Uref(self) -> np.ndarray:
        return np.tile(self.system.u_goal, (self.horizon, 1))

    def Xref(self, t: float) -> np.ndarray:
        """Reference states over the horizon from time t: [T+1, n]."""
        return np.ascontiguousarray(self.reference.sample(t, self.dt, self.horizon + 1), dtype=np.float64)

    def problem(self, Xref: np.ndarray) -> ilqr.Problem:
        s = self.system
        return ilqr.Problem(self.model, self.cost, Xref, self.Uref, s.u_min, s.u_max, self.extra)

    def cost_of(self, x0: np.ndarray, U: np.ndarray, Xref: np.ndarray) -> float:
        """Our cost J of the inputs U rolled out from x0 in our model (the common yardstick)."""
        U = np.clip(U, self.system.u_min, self.system.u_max)
        return float(ilqr.evaluate(self.problem(Xref), self.model.rollout(x0, U), U))


@dataclass
class PeerReport:
    """What one peer solve did; ``cost`` is the peer's own objective value at its solution."""

    u: np.ndarray
    U: np.ndarray
    cost: float
    iterations: int
    converged: bool
    solve_ms: float
    extra: dict = field(default_factory=dict)


def shift_stages(arr: np.ndarray, steps: int) -> np.ndarray:
    """Drop the first ``steps`` rows and repeat the last one: the receding-horizon warm start."""
    if steps <= 0:
        return arr.copy()
    steps = min(steps, arr.shape[0] - 1)
    return np.concatenate([arr[steps:], np.repeat(arr[-1:], steps, axis=0)])


class PeerController:
    """Base of every peer: reference, warm-start bookkeeping and timing around ``_solve``.

    Subclasses implement ``_solve(x0, Xref, shift) -> (U, cost, iterations, converged, extra)``
    where ``shift`` is the number of model steps since the previous solve (None: cold
    start from u_goal, as our MPC's first solve).
    """

    name = "peer"

    def __init__(self, ocp: OCP):
        self.ocp = ocp
        self._t = None

    def reset(self) -> None:
        """Forget the warm start."""
        self._t = None

    def solve(self, x, t: float = 0.0) -> PeerReport:
        x = self.ocp.system.check_state(x)
        start = time.perf_counter()
        Xref = self.ocp.Xref(t)
        shift = None
        if self._t is not None:
            shift = int(round((t - self._t) / self.ocp.dt))
            if not 0 <= shift < self.ocp.horizon:
                shift = None
        U, cost, iterations, converged, extra = self._solve(x, Xref, shift)
        solve_ms = (time.perf_counter() - start) * 1e3
        self._t = t
        U = np.clip(U, self.ocp.system.u_min, self.ocp.system.u_max)
        return PeerReport(U[0].copy(), U, float(cost), int(iterations), bool(converged), solve_ms, extra)

    def _solve(self, x0, Xref, shift):
        raise NotImplementedError
