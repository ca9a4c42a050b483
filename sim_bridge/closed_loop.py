"""A policy driving the MuJoCo plant, without the ROS graph.

The policy is asked for a command once per control period of the system's
description (``System.control_period``: the quadrotor 20 ms = 20 MuJoCo steps
of 1 ms; the cart-pole every 10 ms step) and that command is held in between,
as the simulator node does with the last command it received.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from quattro_ros.control.metrics import evaluate_run
from quattro_ros.systems.base import InputError, System

from .physics import Physics
from .residuals import task_metrics
from .task import TaskSystem


def steps_per_period(system: System, timestep: float) -> int:
    """MuJoCo steps of ``timestep`` s per control period of ``system``."""
    every = int(round(system.control_period / timestep))
    if every < 1 or abs(every * timestep - system.control_period) > 1e-9:
        raise InputError(f"{system.name}: the control period {system.control_period} s is not a whole "
                         f"number of {timestep} s MuJoCo steps")
    return every


@dataclass
class ClosedLoopRun:
    """Samples at the control instants: t [N], X [N, n], U [N, m], Xref [N, n]."""

    t: np.ndarray
    X: np.ndarray
    U: np.ndarray
    Xref: np.ndarray
    x_final: np.ndarray
    t_final: float
    infos: list = field(default_factory=list)
    wall_s: float = 0.0
    diverged_at: float | None = None     # simulated s at which MuJoCo found the plant unstable (the run stopped)

    def evaluate(self, system, tracking: bool = False) -> dict:
        """``control.metrics.evaluate_run`` over the samples plus the final state (``system``: a
        ``System`` or a built-in system's name)."""
        out = run_metrics(system, np.append(self.t, self.t_final), np.vstack([self.X, self.x_final]),
                          np.vstack([self.Xref, self.Xref[-1:]]), tracking=tracking)
        if self.diverged_at is not None:
            out.update(success=False, diverged_at_s=self.diverged_at)
        return out


def run_metrics(system, t, X, Xref, tracking: bool = False) -> dict:
    """How a run sampled at ``t [N]`` with states ``X [N, n]`` did: ``control.metrics.evaluate_run`` for a
    built-in system (a ``System`` or its name), ``residuals.task_metrics`` for a task robot."""
    if isinstance(system, TaskSystem):
        return task_metrics(system, t, X, Xref)
    return evaluate_run(system, t, X, Xref, tracking=tracking)


def run_closed_loop(system: System, policy, x0, duration: float, reference=None,
                    control_every: int | None = None, physics: Physics | None = None) -> ClosedLoopRun:
    sim = physics or Physics(system)
    x0 = system.check_state(x0, "initial state")
    sim.reset(x0)
    every = control_every or steps_per_period(system, sim.timestep)
    period = every * sim.timestep
    n_ctrl = int(round(duration / period))
    T = np.empty(n_ctrl)
    X = np.empty((n_ctrl, system.n))
    U = np.empty((n_ctrl, system.m))
    R = np.empty((n_ctrl, system.n))
    infos = []
    x = np.empty(system.n)
    start = time.perf_counter()
    diverged_at, done = None, n_ctrl
    for i in range(n_ctrl):
        t = i * period
        sim.state(x)   # canonical angles, as a controller on the graph reads them from the wire
        u, info = policy.control(x, t)
        sim.apply(u)
        sim.step(every)
        T[i], X[i], U[i] = t, x, u
        R[i] = system.x_goal if reference is None else reference.sample(t, 1.0, 1)[0]
        infos.append(info)
        if sim.diverged:     # MuJoCo reset the plant itself: nothing after this is the run's
            diverged_at, done = t + period, i + 1
            break
    x_final = sim.state()
    return ClosedLoopRun(T[:done], X[:done], U[:done], R[:done], x_final, done * period, infos,
                         time.perf_counter() - start, diverged_at)
