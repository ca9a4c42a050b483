"""MuJoCo's forward pass compiled against the Python loop it replaced, solve by solve in lockstep.

``python -m quattro_ros.bench.rollouts --system quadrotor --starts 6``: every configuration solves
the same MPC problems - at each control instant of a closed loop in MuJoCo, all of them solve the
same state at the same time, in an order that rotates from one instant to the next, and the plant
takes the first one's command - so a shared machine's drifting speed weighs on all of them alike
and each solve has its partner in the other configurations. The configurations must agree on
every command to the bit (they compute the same thing; the bench stops if they do not).

Configurations (each exact iLQR with the system's MuJoCo overlay, ``config/SYSTEM_mujoco.yaml``: for
the quadrotor ``recycle_every: 1``, ``recycle_steps: 3``, forward differences; for a task robot,
``--system robots/NAME.yaml``, its task file's ``mpc:`` settings, from its start; then ``--params-file``
and ``-p``, all read and checked by mpc_node's table, ``bench/mpc_settings.py``):

- ``before``: the forward pass as a Python loop around ``mj_step`` and MuJoCo's profiling timers on
  (the code before ``sim_bridge.compiled_rollout``);
- ``python_untimed``: the Python loop with the timers paused;
- ``compiled_timed``: the compiled forward pass with the timers on;
- ``after``: the compiled forward pass, timers paused (the default);
- ``batch2`` (only when named): ``after`` with two threads and the line search's step sizes two per
  call (``rollout_batch: 2``).

Reported per configuration: total solve time and its ratio to ``before``, median and p99 of the
solve time, the median of the per-solve ratios to ``before``, ms per solve in each phase and the
rollouts' share of the solve (the forward phase - the solve's first rollout and its line searches -
and the rollouts of an LQR start, over the whole solve time), rollouts per solve and ms per rollout.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from collections import Counter

import numpy as np

from quattro_ros.bench import mpc_settings
from quattro_ros.bench.benchmarks_md import load_average
from quattro_ros.systems import InputError

CONFIGS = {
    "before": {"rollouts": "python", "mj_timers": True},
    "python_untimed": {"rollouts": "python", "mj_timers": False},
    "compiled_timed": {"rollouts": "compiled", "mj_timers": True},
    "after": {"rollouts": "compiled", "mj_timers": False},
    # the line search's step sizes two per call on two threads (not a default row: --configs after batch2)
    "batch2": {"rollouts": "compiled", "mj_timers": False, "threads": 2, "rollout_batch": 2},
}
DEFAULT_CONFIGS = ("before", "python_untimed", "compiled_timed", "after")


class CountingModel:
    """A model's rollouts counted and timed (a thin proxy; everything else passes through)."""

    def __init__(self, model):
        self._m = model
        self.rollouts = 0
        self.rollout_s = 0.0

    def __getattr__(self, name):
        return getattr(self._m, name)

    def _timed(self, fn, count, *args):
        start = time.perf_counter()
        out = fn(*args)
        self.rollout_s += time.perf_counter() - start
        self.rollouts += count
        return out

    def rollout(self, x0, U):
        return self._timed(self._m.rollout, 1, x0, U)

    def rollout_feedback(self, *args):
        return self._timed(self._m.rollout_feedback, 1, *args)

    def rollout_feedback_many(self, Xbar, Ubar, k, K, alphas, *rest):
        return self._timed(self._m.rollout_feedback_many, len(alphas), Xbar, Ubar, k, K, alphas, *rest)


# mpc_node's parameters the bench sets itself, and how
OWNED = {"solver": "exact iLQR", "derivatives": "mujoco", "reference": "hover", "threads": "--threads"}


def overlay_files(system) -> list:
    """The params files under ``--params-file``: a built-in system's ``config/SYSTEM_mujoco.yaml`` (a task
    robot's settings are its task file's ``mpc:``)."""
    from quattro_ros.assembly.factory import is_task
    from quattro_ros.paths import data_dir

    path = None if is_task(system) else data_dir("config") / f"{system.name}_mujoco.yaml"
    return [path] if path is not None and path.is_file() else []


def base_keywords(system, params_files=(), params=()) -> dict:
    """``make_mpc``'s keywords (all but the system and the solver) of every configuration: mpc_node's
    settings from the system's overlay, ``params_files`` and ``params``, the bench's own (``OWNED``) over them."""
    from quattro_ros.assembly.factory import is_task

    name = system.task_path if is_task(system) else system.name
    settings, overrides = mpc_settings.node_settings(name, overlay_files(system) + list(params_files), params,
                                                     owned=OWNED)
    return {**mpc_settings.mpc_keywords(settings, overrides), "derivatives": "mujoco", "reference": "hover"}


def build(system, names, overrides=None, params_files=(), params=()):
    """The configurations ``names``' MPCs over ``base_keywords``; ``overrides``: ``make_mpc`` keywords of all."""
    base = {**base_keywords(system, params_files, params), **(overrides or {})}
    mpcs = {}
    for name in names:
        kw = dict(CONFIGS[name])
        batch = kw.pop("rollout_batch", None)
        mpc, notes = mpc_settings.build(system, "ilqr", base, **kw)
        if notes:
            raise RuntimeError(f"{name}: {notes[0]}")
        if mpc.model.rollouts != kw["rollouts"]:
            raise RuntimeError(f"{name}: asked for {kw['rollouts']} rollouts, got {mpc.model.rollouts}")
        if batch is not None:
            mpc.model.rollout_batch = batch
        mpc.model = CountingModel(mpc.model)
        mpc.warmup()
        mpcs[name] = mpc
    return mpcs


def run(system_name: str, starts, duration: float, names=DEFAULT_CONFIGS, overrides=None, params_files=(),
        params=()) -> dict:
    from quattro_ros.assembly.factory import resolve_system
    from sim_bridge.closed_loop import run_closed_loop

    system = resolve_system(system_name)
    mpcs = build(system, names, overrides, params_files, params)
    for mpc in mpcs.values():
        mpc.model.rollouts, mpc.model.rollout_s = 0, 0.0
    logs = {n: {"solve_ms": [], "phase_ms": Counter(), "iterations": 0} for n in names}
    turn = [0]

    class Lockstep:
        name = "lockstep"

        def control(self, x, t):
            order = names[turn[0] % len(names):] + names[:turn[0] % len(names)]
            turn[0] += 1
            us = {}
            for n in order:
                r = mpcs[n].solve(x, t)
                logs[n]["solve_ms"].append(r.solve_ms)
                logs[n]["phase_ms"].update(r.timings_ms)
                logs[n]["iterations"] += r.iterations
                us[n] = r.u
            first = us[names[0]]
            for n, u in us.items():
                if not np.array_equal(u, first):
                    raise RuntimeError(f"{n} commanded {u}, {names[0]} {first} at t={t}: the configurations "
                                       "must agree to the bit")
            return first, {}

    for i, x0 in enumerate(starts):
        for mpc in mpcs.values():
            mpc.reset()
        run_closed_loop(system, Lockstep(), x0, duration)
        print(f"start {i + 1}/{len(starts)} done, load {load_average()}", file=sys.stderr)

    base = np.array(logs[names[0]]["solve_ms"])
    out = {}
    for n in names:
        ms = np.array(logs[n]["solve_ms"])
        solves = ms.size
        model = mpcs[n].model
        phases = {k: v / solves for k, v in logs[n]["phase_ms"].items()}
        out[n] = {
            **CONFIGS[n], "solves": int(solves), "iterations_per_solve": logs[n]["iterations"] / solves,
            "solve_s_total": float(ms.sum() / 1e3), "solve_ms_median": float(np.median(ms)),
            "solve_ms_p99": float(np.percentile(ms, 99)), "phase_ms_per_solve": phases,
            "rollouts_per_solve": model.rollouts / solves,
            "ms_per_rollout": model.rollout_s * 1e3 / max(model.rollouts, 1),
            "rollout_share": float(model.rollout_s * 1e3 / ms.sum()),
            "speedup_total": float(base.sum() / ms.sum()),
            "speedup_median_paired": float(np.median(base / ms)),
        }
    return out


def summary_lines(out: dict) -> list:
    lines = [f"{'config':16s} {'total s':>8s} {'x':>6s} {'p50 ms':>7s} {'p99 ms':>7s} {'x p50':>6s} "
             f"{'lin':>6s} {'bwd':>6s} {'fwd':>6s} {'roll/solve':>10s} {'ms/roll':>8s} {'roll share':>10s}"]
    for n, r in out.items():
        ph = r["phase_ms_per_solve"]
        lines.append(f"{n:16s} {r['solve_s_total']:8.3f} {r['speedup_total']:6.2f} {r['solve_ms_median']:7.3f} "
                     f"{r['solve_ms_p99']:7.3f} {r['speedup_median_paired']:6.2f} {ph.get('linearize', 0):6.3f} "
                     f"{ph.get('backward', 0):6.3f} {ph.get('forward', 0):6.3f} {r['rollouts_per_solve']:10.2f} "
                     f"{r['ms_per_rollout']:8.3f} {r['rollout_share']:10.1%}")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--system", default="quadrotor", help="cartpole, quadrotor or a task file (robots/NAME.yaml)")
    ap.add_argument("--starts", type=int, default=6, help="closed-loop starts: the scenario start, then held-out ones")
    ap.add_argument("--seed", type=int, default=12345,
                    help="seed of the held-out quadrotor starts (as bench mujoco_tf)")
    ap.add_argument("--duration", type=float, default=0.0, help="s per run (0: the system's scenario length)")
    ap.add_argument("--configs", nargs="+", default=list(DEFAULT_CONFIGS), choices=tuple(CONFIGS),
                    help="the first is the baseline of the ratios")
    ap.add_argument("--threads", type=int, default=1, help="threads of the derivative provider (mpc_node's threads)")
    mpc_settings.add_arguments(ap, "of every configuration, over the system's MuJoCo overlay")
    ap.add_argument("--json", default=None, help="write the results here")
    args = ap.parse_args(argv)
    from quattro_ros.assembly.factory import is_task, resolve_system
    from quattro_ros.bench.tf import closed_loop_starts

    system = resolve_system(args.system)
    if is_task(system):
        starts = system.start[None]          # a task robot: its own start
    else:
        starts = np.vstack([system.start[None], closed_loop_starts(args.system, args.seed, max(args.starts - 1, 1))])
        starts = starts[:args.starts]
    try:
        base_keywords(system, args.params_file, args.params)
    except InputError as exc:
        ap.error(str(exc))
    load0, t0 = load_average(), time.time()
    duration = args.duration or system.scenario_s
    out = run(args.system, starts, duration, tuple(args.configs), {"threads": args.threads}, args.params_file,
              args.params)
    head = (f"# {system.name}, {len(starts)} starts x {duration} s, lockstep; "
            f"{platform.processor() or platform.machine()}; load {load0} -> {load_average()}; "
            f"{time.time() - t0:.0f} s wall")
    print(head)
    print("\n".join(summary_lines(out)))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"args": vars(args), "load": [load0, load_average()], "date": time.strftime("%Y-%m-%d %H:%M"),
                       "results": out}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
