"""``quattro bench robots``: robots from their MJCF and a task file (``robots/*.yaml``).

For each task: closed loops from held-out starts (seeded perturbations of the task's start,
``--seed``; the collector draws from other seeds), exact iLQR with the task's own settings
(its ``mpc:``), and, where ``models/<task>`` holds a model trained for it, iLQR-TF and exact
iLQR with chord steps beside it, on the same starts, taking turns start by start. Reported:
success, time per iteration split into linearization, backward pass (with the residuals'
Gauss-Newton terms), inference and rollouts (the forward pass), solve p50 / p99 and
closed-loop cost. ``--graph-duration S`` also runs each task's graph in realtime for S
simulated seconds and reports its missed periods and solve times.
"""
from __future__ import annotations

import sys

import numpy as np

from quattro_ros.bench.benchmarks_md import table

SHOWCASE = ("robots/double_pendulum.yaml", "robots/pusher_reach.yaml", "robots/ant_stand.yaml")
HELD_OUT_SEED = 4242       # + args.seed: the collector's starts come from its own --seed


def held_out_starts(system, count: int, seed: int) -> np.ndarray:
    """``count`` starts: the task's start with each position coordinate of the chart moved by up to half
    its distance to the goal (at least 0.02), at rest; the first is the task's own start."""
    rng = np.random.default_rng(HELD_OUT_SEED + seed)
    nv = system.n // 2
    spread = np.maximum(0.5 * np.abs(system.start[:nv] - system.x_goal[:nv]), 0.02)
    starts = [system.start.copy()]
    for _ in range(count - 1):
        x = system.start.copy()
        x[:nv] += rng.uniform(-spread, spread)
        x[nv:] = 0.0
        starts.append(x)
    return np.array(starts)


def configurations(system, has_model: bool):
    """(label, controller, settings) side by side: the task's exact iLQR, and with a model iLQR-TF and
    exact iLQR with chord steps (the strongest exact configuration)."""
    out = [("exact iLQR", "ilqr", {})]
    if has_model:
        out += [("exact iLQR, chord steps", "ilqr", {"recycle_every": 1, "recycle_steps": 3}),
                ("iLQR-TF", "ilqr_tf", {})]
    return out


def task_options(task: str) -> dict:
    """``make_policy``'s options for a task as ``quattro sim`` takes them: mpc_node's settings (its table,
    then the task file's ``mpc:``) and the blender's."""
    from quattro_ros.nodes import blender_node, mpc_node
    from quattro_ros.nodes.parameters import settings_from_args
    from quattro_ros.tools.sim import policy_options

    mpc_settings = settings_from_args(mpc_node.PARAMETERS, task_defaults=True, given={"system": task})[0]
    blender_settings = settings_from_args(blender_node.PARAMETERS, given={"system": task})[0]
    return policy_options(mpc_settings, blender_settings, fpga=False)


def closed_loops(task: str, system, starts, configs) -> list[dict]:
    from quattro_ros.assembly.factory import make_policy
    from quattro_ros.control.metrics import closed_loop_cost
    from sim_bridge.closed_loop import run_closed_loop

    base = task_options(task)
    policies = []
    for label, controller, settings in configs:
        policy, mpc, notes = make_policy(system, controller, **{**base, **settings})
        policies.append((label, policy, mpc, notes))
    logs = {label: {"runs": [], "solves": []} for label, *_ in configs}
    for x0 in starts:                    # configurations take turns start by start: drift hits all alike
        for label, policy, mpc, notes in policies:
            mpc.reset()
            run = run_closed_loop(system, policy, x0, system.scenario_s, reference=mpc.reference)
            metrics = run.evaluate(system)
            solves = [i for i in run.infos if "solve_ms" in i]
            logs[label]["solves"] += solves
            logs[label]["runs"].append({
                "success": bool(metrics["success"]), "final_state_error": metrics["final_state_error"],
                "residual_norms": metrics.get("residual_norms", {}),
                "cost": closed_loop_cost(run.X, run.U, run.Xref, system.u_goal, system.cost.Q, system.cost.R),
                "notes": notes})
            print(f"{system.name:16s} {label:24s} start {len(logs[label]['runs'])}: success "
                  f"{metrics['success']}, {np.median([s['solve_ms'] for s in solves]):.2f} ms p50", file=sys.stderr)
    out = []
    for label, *_ in configs:
        solves, runs = logs[label]["solves"], logs[label]["runs"]
        ms = np.array([s["solve_ms"] for s in solves])
        iters = np.array([max(s["iterations"], 1) for s in solves])
        phase = {k: float(np.sum([s["timings_ms"][k] for s in solves]) / np.sum(iters))
                 for k in ("linearize", "backward", "predict", "forward")}
        out.append({"config": label, "starts": len(runs), "successes": sum(r["success"] for r in runs),
                    "per_iteration_ms": float(np.sum(ms) / np.sum(iters)), "phase_ms_per_iteration": phase,
                    "solve_ms_p50": float(np.median(ms)), "solve_ms_p99": float(np.percentile(ms, 99)),
                    "solve_ms_total": float(np.sum(ms)), "iterations_mean": float(np.mean(iters)),
                    "fallbacks": int(sum(s["fallbacks"] for s in solves)),
                    "cost_total": float(sum(r["cost"] for r in runs)), "runs": runs})
    return out


def realtime_graph(task: str, duration: float) -> dict:
    """The task's graph on the embedded middleware in realtime: missed periods and solve times."""
    from quattro_ros.tools.launch import Graph

    g = Graph(task, "realtime", [], duration).start()
    try:
        g.wait_sim_time(duration, 300.0 + 3 * duration)
        s = g.summary()
    finally:
        g.stop()
    steps = s["sim"]["steps"] or 0
    return {"success": s["success"], "steps": steps, "missed_periods": s["sim"]["missed_periods"],
            "missed_share": (s["sim"]["missed_periods"] or 0) / max(steps, 1), "solve_ms_p50": s["solve"]["ms_p50"],
            "solve_ms_p99": s["solve"]["ms_p99"], "solves_over_period": s["solve"]["solves_over_period"],
            "to_lqr": s["blender"]["to_lqr"]}


def run_suite(args) -> dict:
    from quattro_ros.assembly.factory import default_model_path, resolve_system

    starts_per_task = args.starts or 5
    results = []
    for task in args.systems:
        system = resolve_system(task)
        has_model = (default_model_path(system.name) / "model_card.json").is_file()
        starts = held_out_starts(system, starts_per_task, args.seed)
        entry = {"task": task, "system": system.name, "nq_nv_nu": [int(system.origin.size), system.n // 2, system.m],
                 "horizon": system.default_horizon, "control_period": system.control_period,
                 "configs": closed_loops(task, system, starts, configurations(system, has_model))}
        if args.graph_duration:
            entry["realtime"] = realtime_graph(task, args.graph_duration)
        results.append(entry)
    rows = []
    for e in results:
        exact = e["configs"][0]
        for c in e["configs"]:
            p = c["phase_ms_per_iteration"]
            rows.append((e["system"], "/".join(map(str, e["nq_nv_nu"])), e["horizon"], c["config"],
                         f"{c['successes']}/{c['starts']}", f"{c['per_iteration_ms']:.2f}",
                         f"{p['linearize']:.2f} / {p['backward']:.2f} / {p['predict']:.2f} / {p['forward']:.2f}",
                         f"{c['solve_ms_p50']:.2f} / {c['solve_ms_p99']:.2f}", f"{c['iterations_mean']:.2f}",
                         f"{c['solve_ms_total'] / exact['solve_ms_total']:.2f}x",
                         f"{c['cost_total'] / exact['cost_total'] - 1:+.2%}", c["fallbacks"]))
    body = (f"## Robots from their MJCF\n\n`quattro bench robots --starts {starts_per_task} --seed {args.seed}"
            + (f" --graph-duration {args.graph_duration:g}" if args.graph_duration else "")
            + "`: each task's closed loop (its `duration`) from held-out starts (the task's start and seeded "
            "perturbations of it), the configurations taking turns start by start. Time per iteration is all "
            "solve time over all iterations; its phases: linearization (MuJoCo's finite differences), backward "
            "pass (with the residuals' Gauss-Newton terms), inference, rollouts (the line search's forward "
            "passes). Total and cost are against the task's exact iLQR on the same starts.\n\n"
            + table(["robot", "nq/nv/nu", "T", "solver", "success", "ms/iter",
                     "linearize / backward / inference / rollouts ms", "solve p50 / p99 ms", "iters/solve",
                     "total vs exact", "cost vs exact", "fallbacks"], rows))
    realtime = [(e["system"], f"{e['control_period'] * 1e3:g} ms", e["realtime"]["steps"],
                 f"{e['realtime']['missed_periods']} ({e['realtime']['missed_share']:.2%})",
                 f"{e['realtime']['solve_ms_p50']} / {e['realtime']['solve_ms_p99']}", e["realtime"]["to_lqr"],
                 e["realtime"]["success"]) for e in results if "realtime" in e]
    if realtime:
        body += ("\n\nRealtime graph (`quattro launch`, embedded DDS middleware), "
                 f"{args.graph_duration:g} simulated s per robot:\n\n"
                 + table(["robot", "period", "periods", "missed", "solve p50 / p99 ms", "to LQR", "success"],
                         realtime))
    return {"results": results, "markdown": body}
