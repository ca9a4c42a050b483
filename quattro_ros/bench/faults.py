"""``quattro bench faults``: a frozen or killed MPC hands the cart-pole over to the blender's LQR.

The cart-pole graph in realtime (100 Hz) from ``START`` (pole 0.15 rad off
upright, so the fault lands in a transient); at ``fault_at`` s of sim time the
MPC process is frozen with SIGSTOP for ``FREEZE_S`` s and resumed, or killed
with SIGKILL. The run goes on ``AFTER_S`` s after the fault. A run holds when
|theta| stays under ``THETA_LIMIT`` rad from the fault on (and at all).

Every combination of fault x middleware (DDS always, rclpy where importable)
x load (quiet, both cores busy with spinning processes) runs ``--runs`` times,
each at another fault time. The property holds only if every run holds.
"""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time

import numpy as np

from quattro_ros.tools.launch import Graph

START = [0.1, 0.0, 0.15, 0.0]
FAULTS = ("sigstop", "sigkill")
FREEZE_S = 2.0
AFTER_S = 3.0
THETA_LIMIT = 0.2
FAULT_TIMES = (0.2, 0.5, 1.0, 0.3, 2.0, 0.7, 1.5, 0.4)   # s of sim time, one per run (cycled)


def middlewares() -> list[str]:
    from quattro_ros.middleware import rclpy_status
    return ["dds"] + (["rclpy"] if rclpy_status()[0] else [])


@contextlib.contextmanager
def busy_cores(count: int | None = None):
    """``count`` (default: every core) processes spinning at full speed while the block runs."""
    count = count or os.cpu_count() or 1
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]
    try:
        yield procs
    finally:
        for p in procs:
            p.kill()
            p.wait()


def fault_run(fault: str, middleware: str, fault_at: float, log_dir=None) -> dict:
    """One run; returns max |theta| before and after the fault, the blender's hand-overs and the nodes' counts."""
    if fault not in FAULTS:
        raise ValueError(f"fault must be one of {FAULTS}, got {fault!r}")
    duration = fault_at + (FREEZE_S if fault == "sigstop" else 0.0) + AFTER_S
    g = Graph("cartpole", "realtime", [f"sim_node:initial_state:={START}"], duration=duration,
              middleware=middleware, log_dir=log_dir)
    error, t_fault = None, float("nan")
    try:
        g.start()
        g.wait_sim_time(fault_at, 300)
        t_fault = g.sim_time()
        if fault == "sigstop":
            g.signal_node("mpc_node", signal.SIGSTOP)
            time.sleep(FREEZE_S)
            g.signal_node("mpc_node", signal.SIGCONT)
        else:
            g.kill_node("mpc_node", signal.SIGKILL)
        g.wait_for(lambda: g.sim_time() >= duration - 0.05, duration * 4 + 60, "the end of the run")
        time.sleep(0.6)                                   # the last diagnostics
    except RuntimeError as exc:
        error = str(exc)[:500]
    finally:
        summary = g.summary() if g.monitor else {}
        g.stop()
    t, X = g.trajectory()
    theta = np.abs(X[:, 2]) if len(t) else np.array([np.inf])
    after = theta[t >= t_fault] if len(t) and np.isfinite(t_fault) else theta
    blender = summary.get("blender", {})
    return {"fault": fault, "middleware": middleware, "fault_at_s": float(t_fault),
            "theta_max": float(theta.max()), "theta_max_after_fault": float(after.max()) if len(after) else None,
            "holds": error is None and bool(len(after)) and float(theta.max()) < THETA_LIMIT,
            "to_lqr": blender.get("to_lqr"), "to_blend": blender.get("to_blend"), "blender_mode_end": blender.get("mode"),
            "missed_periods": summary.get("sim", {}).get("missed_periods"),
            "stale_states": summary.get("solve", {}).get("stale_states"), "error": error,
            "sim_time_s": float(t[-1]) if len(t) else None}


def run_matrix(runs: int, mws=None, loads=("quiet", "busy"), faults=FAULTS) -> list[dict]:
    results = []
    for load in loads:
        with busy_cores() if load == "busy" else contextlib.nullcontext():
            for mw in mws or middlewares():
                for fault in faults:
                    for i in range(runs):
                        r = fault_run(fault, mw, FAULT_TIMES[i % len(FAULT_TIMES)])
                        r["load"] = load
                        results.append(r)
                        print(f"faults: {load} {mw} {fault} run {i + 1}/{runs}: theta max {r['theta_max']:.3f} "
                              f"rad, holds {r['holds']}", file=sys.stderr, flush=True)
    return results


def run_suite(args) -> dict:
    from quattro_ros.bench.benchmarks_md import table
    runs = getattr(args, "runs", None) or 5
    results = run_matrix(runs, getattr(args, "middlewares", None))
    groups = {}
    for r in results:
        groups.setdefault((r["fault"], r["middleware"], r["load"]), []).append(r)
    rows = [(f, mw, load, f"{sum(r['holds'] for r in rs)} / {len(rs)}",
             f"{max(r['theta_max'] for r in rs):.3f}",
             " ".join(f"{r['theta_max']:.3f}" for r in rs),
             f"{min(r['fault_at_s'] for r in rs):.2f}-{max(r['fault_at_s'] for r in rs):.2f}")
            for (f, mw, load), rs in groups.items()]
    body = (f"## Faults\n\n`quattro bench faults --runs {runs}`: the cart-pole graph in realtime at 100 Hz from "
            f"{START}; the MPC frozen with SIGSTOP for {FREEZE_S:g} s and resumed, or killed with SIGKILL, at a "
            f"different sim time in each run; {AFTER_S:g} s more after the fault. A run holds when |theta| < "
            f"{THETA_LIMIT} rad throughout. Busy: one process spinning per core for the whole row.\n\n"
            + table(["fault", "middleware", "load", "runs holding", "max |theta| rad", "max |theta| per run",
                     "fault at (s)"], rows))
    return {"results": results, "markdown": body}
