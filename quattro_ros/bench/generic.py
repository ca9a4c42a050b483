"""``quattro bench generic``: the two shipped systems through the generic path, as a regression check.

Each built-in system (``quattro_ros/systems/cartpole.py``, ``quadrotor.py``, with MuJoCo's
derivatives of its MJCF: ``derivatives: mujoco``) and its task file (``robots/<system>_mjcf.yaml``:
the same MJCF and the same weights through ``sim_bridge.task``, MuJoCo its only model) drive the
MuJoCo plant from the same starts with exact iLQR. The two closed loops run in lockstep in one
process: at every control instant both controllers solve, one after the other (which one goes
first alternates from start to start), so a shared machine's drifting speed weighs on both alike.

The task run's states (the chart ``[dq, qvel]`` around the goal) are mapped back, through
``qpos, qvel``, to the built-in state vector (for the quadrotor the Euler angles, unwrapped along
the run), and both runs are scored with the built-in system's ``closed_loop_cost`` and its own
weights ``Q``, ``R``. Targets: the task's cost within ``COST_TOL`` of the built-in's on every
start, and its time per iteration (median over the solves of solve time / iterations) within
``TIME_TOL`` of the built-in's.
"""
from __future__ import annotations

import sys
import time

import numpy as np

from quattro_ros.assembly.factory import make_policy
from quattro_ros.bench.benchmarks_md import load_average, utc_now
from quattro_ros.markdown import table
from quattro_ros.control.ilqr import PHASES
from quattro_ros.control.metrics import closed_loop_cost
from quattro_ros.paths import data_dir
from quattro_ros.systems import get_system

TASK_FILES = {"cartpole": "cartpole_mjcf.yaml", "quadrotor": "quadrotor_mjcf.yaml"}
COST_TOL = 0.01      # |task cost / built-in cost - 1| on every start
TIME_TOL = 0.10      # task ms/iteration / built-in ms/iteration - 1
DEFAULT_STARTS = 6
DIFFERENCES = (
    "What a task file cannot say the same way: the cart-pole's LQR fallback (the start of a solve without a "
    "finished plan, and `lqr` / `blend`) has its own weights Q = diag(1, 0.1, 10, 0.1) in the built-in system, "
    "a task's LQR uses the task's cost; the cart-pole's paper terminal weight (`terminal_cost: paper`) "
    "diag(50, 6, 100, 0.1) is not a multiple of Q (both runs here use the default `terminal_cost: lqr`, the DARE "
    "of the same Q, R at the goal). The quadrotor's Euler-angle weights sit on the chart's rotation vector "
    "around the goal's orientation (equal to first order about hover, so the two MPCs solve slightly "
    "different problems away from it), and its task file plans at `plan_step: 0.01` over the MJCF's 1 ms "
    "plant, as the built-in system's dt does.")


def task_path(system_name: str):
    """The task file of a built-in system: ``robots/<system>_mjcf.yaml``."""
    return data_dir("robots") / TASK_FILES[system_name]


def load_pair(system_name: str):
    """(the built-in ``System``, its ``TaskSystem``), checked to have the same sizes. Both take the
    commands in the MJCF's actuator order (the built-in's input names are its own: ``force`` for the
    cart-pole's ``cart_force``)."""
    from sim_bridge.task import load_task
    system, task = get_system(system_name), load_task(task_path(system_name))
    if (task.n, task.m) != (system.n, system.m):
        raise ValueError(f"{task.task_path}: n={task.n}, m={task.m}, but {system_name} has n={system.n}, m={system.m}")
    return system, task


def to_task_state(system, task, x) -> np.ndarray:
    """A built-in state ``x`` as the task's chart state (through ``qpos, qvel``)."""
    from sim_bridge.state_maps import state_map
    smap = state_map(system.name)
    qpos, qvel = np.empty(smap.nq), np.empty(smap.nv)
    smap.to_mj(np.asarray(x, float), qpos, qvel)
    return task.state_from_mj(qpos, qvel)


def to_builtin_states(system, task, X, x0) -> np.ndarray:
    """The task's chart states ``X [N, 2 nv]`` as built-in states; Euler angles unwrapped from ``x0`` on."""
    from sim_bridge.state_maps import state_map
    smap, cmap = state_map(system.name), task.state_map()
    qpos, qvel = np.empty(smap.nq), np.empty(smap.nv)
    out, ref = np.empty((len(X), system.n)), np.asarray(x0, float)
    for i, x in enumerate(X):
        cmap.to_mj(x, qpos, qvel)
        smap.from_mj(qpos, qvel, out[i], ref=ref)
        ref = out[i]
    return out


def lockstep(entries, duration: float):
    """``sim_bridge.closed_loop.run_closed_loop`` for several ``(system, policy, x0)`` at once: at each
    control instant every policy solves in turn, each on its own plant. Each run is the one
    ``run_closed_loop`` gives alone (same plant, same steps); only the timings are interleaved."""
    from sim_bridge.closed_loop import ClosedLoopRun, steps_per_period
    from sim_bridge.physics import Physics
    loops = []
    for system, policy, x0 in entries:
        sim = Physics(system)
        sim.reset(system.check_state(x0, "initial state"))
        every = steps_per_period(system, sim.timestep)
        n_ctrl = int(round(duration / (every * sim.timestep)))
        loops.append({"system": system, "policy": policy, "sim": sim, "every": every, "period": every * sim.timestep,
                      "T": np.empty(n_ctrl), "X": np.empty((n_ctrl, system.n)), "U": np.empty((n_ctrl, system.m)),
                      "x": np.empty(system.n), "infos": [], "wall": 0.0})
    n_ctrl = loops[0]["T"].size
    if any(lp["T"].size != n_ctrl or abs(lp["period"] - loops[0]["period"]) > 1e-12 for lp in loops):
        raise ValueError("lockstep runs need the same control period")
    for i in range(n_ctrl):
        for lp in loops:
            start = time.perf_counter()
            t = i * lp["period"]
            lp["sim"].state(lp["x"])
            u, info = lp["policy"].control(lp["x"], t)
            lp["sim"].apply(u)
            lp["sim"].step(lp["every"])
            lp["T"][i], lp["X"][i], lp["U"][i] = t, lp["x"], u
            lp["infos"].append(info)
            lp["wall"] += time.perf_counter() - start
    runs = []
    for lp in loops:
        Xref = np.tile(lp["system"].x_goal, (n_ctrl, 1))
        runs.append(ClosedLoopRun(lp["T"], lp["X"], lp["U"], Xref, lp["sim"].state(), n_ctrl * lp["period"],
                                  lp["infos"], lp["wall"]))
    return runs


def builtin_cost(system, X, U) -> float:
    """The built-in system's closed-loop cost of states ``X`` (its coordinates) and commands ``U``."""
    Xref = np.tile(system.x_goal, (len(X), 1))
    return closed_loop_cost(X, U, Xref, system.u_goal, system.cost.Q, system.cost.R)


def _timing(infos) -> dict:
    per_it = np.array([i["solve_ms"] / i["iterations"] for i in infos])
    iters = np.array([i["iterations"] for i in infos])
    phase = {p: float(sum(i["timings_ms"][p] for i in infos) / iters.sum()) for p in PHASES}
    return {"median_ms_per_iteration": float(np.median(per_it)), "p10_ms": float(np.percentile(per_it, 10)),
            "p90_ms": float(np.percentile(per_it, 90)),
            "mean_ms_per_iteration": float(sum(i["solve_ms"] for i in infos) / iters.sum()),
            "phase_ms_per_iteration": phase, "iterations_per_solve": float(iters.mean()), "solves": int(iters.size)}


def compare(system_name: str, starts, duration: float, log=None) -> dict:
    """Both paths from each start in lockstep: costs (built-in weights, built-in coordinates), timings."""
    from sim_bridge.closed_loop import run_metrics
    system, task = load_pair(system_name)
    pol_b, mpc_b, _ = make_policy(system, "ilqr", derivatives="mujoco")
    pol_t, mpc_t, _ = make_policy(task, "ilqr")
    per_start, infos = [], {"builtin": [], "task": []}
    for k, x0 in enumerate(starts):
        mpc_b.reset()
        mpc_t.reset()
        entries = [("builtin", (system, pol_b, x0)), ("task", (task, pol_t, to_task_state(system, task, x0)))]
        if k % 2:
            entries.reverse()
        runs = dict(zip([e[0] for e in entries], lockstep([e[1] for e in entries], duration)))
        rb, rt = runs["builtin"], runs["task"]
        Xt = to_builtin_states(system, task, rt.X, x0)
        cb, ct = builtin_cost(system, rb.X, rb.U), builtin_cost(system, Xt, rt.U)
        xt_final = to_builtin_states(system, task, rt.x_final[None], Xt[-1])[0]
        ok_b = run_metrics(system, np.append(rb.t, rb.t_final), np.vstack([rb.X, rb.x_final]),
                           np.tile(system.x_goal, (len(rb.X) + 1, 1)))["success"]
        ok_t = run_metrics(system, np.append(rt.t, rt.t_final), np.vstack([Xt, xt_final]),
                           np.tile(system.x_goal, (len(Xt) + 1, 1)))["success"]
        tb, tt = _timing(rb.infos), _timing(rt.infos)
        infos["builtin"] += rb.infos
        infos["task"] += rt.infos
        row = {"start": np.asarray(x0).tolist(), "cost_builtin": cb, "cost_task": ct, "cost_ratio": ct / cb,
               "max_state_difference": float(np.abs(Xt - rb.X).max()),
               "max_command_difference": float(np.abs(rt.U - rb.U).max()),
               "success_builtin": bool(ok_b), "success_task": bool(ok_t),
               "time_ratio": tt["median_ms_per_iteration"] / tb["median_ms_per_iteration"],
               "time_ratio_p10": tt["p10_ms"] / tb["p10_ms"],
               "builtin": tb, "task": tt, "first": entries[0][0]}
        per_start.append(row)
        if log:
            log(f"{system_name} start {k + 1}/{len(starts)}: cost {cb:.6g} / {ct:.6g} (x{ct / cb:.5f}), ms/iter "
                f"{tb['median_ms_per_iteration']:.3f} / {tt['median_ms_per_iteration']:.3f} "
                f"(x{row['time_ratio']:.3f}), load {load_average()}")
    tb, tt = _timing(infos["builtin"]), _timing(infos["task"])
    costs_b = np.array([r["cost_builtin"] for r in per_start])
    costs_t = np.array([r["cost_task"] for r in per_start])
    ratios = costs_t / costs_b
    out = {"system": system_name, "task_file": f"robots/{TASK_FILES[system_name]}", "duration_s": duration,
           "horizon": mpc_b.settings.horizon, "task_horizon": mpc_t.settings.horizon,
           "dt": system.dt, "task_dt": task.dt, "control_period": system.control_period,
           "task_control_period": task.control_period, "starts": per_start,
           "cost_ratio_total": float(costs_t.sum() / costs_b.sum()),
           "cost_ratio_worst": float(ratios[np.argmax(np.abs(ratios - 1.0))]),
           "builtin": tb, "task": tt,
           "time_ratio": tt["median_ms_per_iteration"] / tb["median_ms_per_iteration"],
           "mean_time_ratio": tt["mean_ms_per_iteration"] / tb["mean_ms_per_iteration"],
           "phase_ratio": {p: tt["phase_ms_per_iteration"][p] / tb["phase_ms_per_iteration"][p]
                           for p in ("linearize", "backward", "forward")}}
    out["cost_ok"] = bool(np.all(np.abs(ratios - 1.0) <= COST_TOL))
    out["time_ok"] = bool(out["time_ratio"] <= 1.0 + TIME_TOL)
    return out


def starts_for(system_name: str, seed: int, count: int) -> np.ndarray:
    """The held-out closed-loop starts of ``bench tf`` (the cart-pole grid, the quadrotor's Latin
    hypercube with ``seed``), ``count`` of them drawn as that bench draws a subset."""
    from quattro_ros.bench.tf import closed_loop_starts
    return closed_loop_starts(system_name, seed, count)


def phases(r) -> str:
    return " / ".join(f"{r['phase_ms_per_iteration'][p]:.3f}" for p in ("linearize", "backward", "forward"))


def run_suite(args) -> dict:
    count = args.starts or DEFAULT_STARTS
    duration = getattr(args, "duration", None)
    results, utc = [], utc_now()

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    for name in args.systems:
        system = get_system(name)
        results.append(compare(name, starts_for(name, args.seed, count), duration or system.scenario_s, log))
    rows, start_rows = [], []
    for r in results:
        for path in ("builtin", "task"):
            t = r[path]
            label = "built-in, derivatives: mujoco" if path == "builtin" else f"task {r['task_file']}"
            ratio = f"{r['cost_ratio_total']:.5f} (worst {r['cost_ratio_worst']:.5f})"
            rows.append((r["system"], label, f"{sum(s['cost_' + path] for s in r['starts']):.5g}",
                         "1" if path == "builtin" else ratio,
                         f"{t['median_ms_per_iteration']:.3f}", f"{t['p10_ms']:.3f} / {t['p90_ms']:.3f}",
                         "1" if path == "builtin" else f"{r['time_ratio']:.3f}", phases(t),
                         f"{t['iterations_per_solve']:.3f}",
                         sum(s["success_" + path] for s in r["starts"])))
        for k, s in enumerate(r["starts"]):
            start_rows.append((r["system"], k + 1, ", ".join(f"{v:.3g}" for v in s["start"]),
                               f"{s['cost_builtin']:.6g}", f"{s['cost_task']:.6g}", f"{s['cost_ratio']:.6f}",
                               f"{s['max_state_difference']:.1e}", f"{s['time_ratio']:.3f} / {s['time_ratio_p10']:.3f}",
                               s["first"]))
    verdict = "; ".join(f"{r['system']}: cost {'within' if r['cost_ok'] else 'NOT within'} {COST_TOL:.0%} on every "
                        f"start, time per iteration {'within' if r['time_ok'] else 'NOT within'} {TIME_TOL:.0%} "
                        f"(x{r['time_ratio']:.3f})" for r in results)
    systems = " ".join(args.systems)
    body = (f"## The shipped systems through the generic path (task files)\n\n"
            f"`quattro bench generic --systems {systems} --starts {count}"
            + (f" --duration {duration}" if duration else "") + f"` ({utc} UTC): "
            "each built-in system with MuJoCo's derivatives (`derivatives: mujoco`) beside its task file "
            "(`robots/<system>_mjcf.yaml`: the same MJCF and weights through `sim_bridge.task`), exact iLQR, "
            f"from the same {count} held-out starts of `bench tf` (seed {args.seed} for the quadrotor), "
            + (f"{duration} s each" if duration else "the systems' scenario lengths (cart-pole 15 s, quadrotor 10 s)")
            + ". The two closed loops run in lockstep, both solving at every control instant (who solves first "
            "alternates by start). Cost: the built-in system's `closed_loop_cost` with its own Q, R on both runs' "
            "states in the built-in coordinates (the task's chart states mapped through qpos, qvel), summed over "
            "the starts; ratio = task / built-in (worst: the start farthest from 1). Time per iteration: median "
            "(p10 / p90) over all solves of solve time / iterations, ratio = task / built-in of the medians; per "
            "start also the ratio of the p10s (on a loaded machine the solve times are bimodal and a median can sit "
            "between the modes; pooled over starts run under different loads, the p10 can too, so it is given per "
            "start only); phases: mean ms per iteration.\n\n"
            + table(["system", "path", "cost (sum)", "cost ratio", "median ms/iter", "p10 / p90",
                     "ms/iter ratio", "phases ms/iter: linearize / backward / forward", "iters/solve",
                     "successes"], rows)
            + f"\n\nTargets (cost {COST_TOL:.0%}, time {TIME_TOL:.0%}): {verdict}.\n\n{DIFFERENCES}\n\nPer start:\n\n"
            + table(["system", "start", "x0 (built-in coordinates)", "cost built-in", "cost task", "ratio",
                     "max state difference", "ms/iter ratio (median / p10)", "first to solve"], start_rows))
    return {"results": results, "markdown": body}
