"""Closed-loop policies: a state and a time in, a command out.

Each policy has ``name`` and ``control(x, t) -> (u, info)`` where ``info`` is
a dict of what the step did (solve time, iterations, cost, ...). They wrap the
controllers of this package so a simulation loop, a benchmark or a node can
drive any of them the same way.
"""
from __future__ import annotations

from .blend import OutputBlend
from .lqr import LQRController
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
    """The paper's output blender (``OutputBlend``, as ``blender_node`` blends) on the MPC's own solve."""

    name = "blend"

    def __init__(self, mpc: MPCController, lqr: LQRController, blend: OutputBlend):
        self.mpc, self.lqr, self.blend = mpc, lqr, blend

    def control(self, x, t):
        report = self.mpc.solve(x, t)
        u, w = self.blend(report.u, self.lqr.command(x, report.Xref[0]), report.cost)
        info = report_info(report)
        info["blend_weight"] = w
        return u, info
