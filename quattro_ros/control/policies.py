"""Closed-loop policies: a state and a time in, a command out.

Each policy has ``name`` and ``control(x, t) -> (u, info)`` where ``info`` is
a dict of what the step did (solve time, iterations, cost, ...). They wrap the
controllers of this package so a simulation loop, a benchmark or a node can
drive any of them the same way.
"""
from __future__ import annotations

import numpy as np

from .lqr import LQRController, blend, blend_weight
from .mpc import MPCController


def report_info(report) -> dict:
    return {"solve_ms": report.solve_ms, "iterations": report.iterations, "cost": report.cost,
            "converged": report.converged, "fallbacks": report.fallbacks,
            "predicted_iterations": report.predicted_iterations, "timings_ms": report.timings_ms,
            "solver": report.solver, "backend": report.backend}


class LQRPolicy:
    name = "lqr"

    def __init__(self, lqr: LQRController, reference=None):
        self.lqr, self.reference = lqr, reference

    def control(self, x, t):
        ref = None if self.reference is None else self.reference.sample(t, 1.0, 1)[0]
        return self.lqr.command(x, ref), {}


class MPCPolicy:
    name = "mpc"

    def __init__(self, mpc: MPCController):
        self.mpc = mpc

    def control(self, x, t):
        report = self.mpc.solve(x, t)
        return report.u, report_info(report)


class BlendPolicy:
    """The paper's output blender: u = w u_mpc + (1 - w) u_lqr with w from the MPC's cost."""

    name = "blend"

    def __init__(self, mpc: MPCController, lqr: LQRController, eps_low: float, eps_high: float):
        blend_weight(0.0, eps_low, eps_high)  # validates the thresholds now, not mid-run
        self.mpc, self.lqr = mpc, lqr
        self.eps_low, self.eps_high = eps_low, eps_high

    def control(self, x, t):
        report = self.mpc.solve(x, t)
        w = blend_weight(report.cost, self.eps_low, self.eps_high)
        u = blend(report.u, self.lqr.command(x, report.Xref[0]), w)
        info = report_info(report)
        info["blend_weight"] = w
        return np.clip(u, self.mpc.system.u_min, self.mpc.system.u_max), info
