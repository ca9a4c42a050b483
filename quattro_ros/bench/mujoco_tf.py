"""Exact iLQR against iLQR-TF in closed loop with one derivative provider, side by side.

``python -m quattro_ros.bench.mujoco_tf --system quadrotor --starts 4``: every
configuration drives the MuJoCo plant from the same starts (the paper's scenario start
first, then held-out starts of ``bench tf``), the configurations taking turns start by
start so a shared machine's drifting speed weighs on all of them alike.

Reported per configuration, with every solve counted (fallbacks and periodic exact
refreshes at their full cost):

- mean ms per iteration = all solve time / all iterations, and its ratio to exact iLQR
  with the same threads;
- total solve time, median and p99 of the solve time, and the p99 once settled: the solves
  after each start's first ``--settle`` (the start's transient, which a node running on
  meets only at a start, a reset or a disturbance);
- fallbacks (rejected predictions) per iteration, how many of them the recycled derivatives
  answered and how many paid for an exact iteration, and how often each fallback reason came;
- closed-loop cost per start against exact iLQR with the same threads (worst ratio).

Every configuration is a set of mpc_node's parameters, read and checked by the node's table
(``bench/mpc_settings.py``): ``--params-file`` and ``-p`` the base, then the bench's flags, ``--set`` and a
variant's ``key=value`` (a key mpc_node does not declare, or a value it would refuse, is refused).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter

import numpy as np

from quattro_ros.systems import SYSTEMS, InputError, get_system
from quattro_ros.bench import mpc_settings
from quattro_ros.bench.benchmarks_md import load_average
from quattro_ros.assembly.factory import REFERENCES, make_reference

SETTLE_SOLVES = 10   # a start's first solves, its transient (about 0.2 s at 50 Hz)
# mpc_node's parameters one run of the bench shares (--system, --derivatives, --reference): not a variant's
SHARED = ("system", "derivatives", "reference")


def parse_variant(text: str):
    """``name:key=value,key=value`` -> (name, {key: value}) of mpc_node's parameters, read as ``-p key:=value``
    (InputError for a key mpc_node does not declare, or one of ``SHARED``)."""
    name, _, rest = text.partition(":")
    values = mpc_settings.assignments([kv for kv in rest.split(",") if kv], f"variant {name}")
    shared = [k for k in SHARED if k in values]
    if shared:
        raise InputError(f"variant {name}: {shared[0]} is the run's (--{shared[0]}), the same for every variant")
    return name, values


def configurations(threads, refresh, model_path, tf_settings, solvers=("ilqr", "ilqr_tf"), variants=(),
                   exact_variants=()):
    """(label, make_mpc keywords) for exact iLQR (and each named variant of its settings: the baselines
    that share a lever with iLQR-TF) and iLQR-TF at each thread count, and for iLQR-TF each refresh
    period (or each named variant of its settings)."""
    variants = list(variants) or [(f"refresh{r}", {"tf_refresh_every": r}) for r in refresh]
    out = []
    for th in threads:
        if "ilqr" in solvers:
            out.append((f"ilqr t{th}", {"solver": "ilqr", "threads": th}))
            out += [(f"ilqr t{th} {name}", {"solver": "ilqr", "threads": th, **extra}) for name, extra in exact_variants]
        if "ilqr_tf" in solvers:
            for name, extra in variants:
                out.append((f"ilqr_tf t{th} {name}", {"solver": "ilqr_tf", "threads": th, "model_path": model_path,
                                                      **tf_settings, **extra}))
    return out


def run_one(system, mpc, x0, duration, reference):
    """One closed-loop run in MuJoCo; per-solve records."""
    from sim_bridge.closed_loop import run_closed_loop
    from quattro_ros.control.metrics import closed_loop_cost

    records = []

    class Recorder:
        name = "mpc"

        def control(self, x, t):
            r = mpc.solve(x, t)
            records.append(r)
            return r.u, {}

    mpc.reset()
    run = run_closed_loop(system, Recorder(), x0, duration, reference=reference)
    tracking = reference is not None
    metrics = run.evaluate(system.name, tracking=tracking)
    cost = closed_loop_cost(run.X, run.U, run.Xref, system.u_goal, system.cost.Q, system.cost.R)
    return records, metrics, float(cost)


def keywords(system_name: str, configs, derivatives: str, reference: str, params_files=(), params=()) -> dict:
    """label -> ``make_mpc`` keywords (``solver`` among them) of each configuration (mpc_node's parameters,
    ``None`` for the base's), over the base of ``params_files`` and ``params``: all checked by mpc_node's
    table before any MPC is built (InputError: the node's message, with the configuration's label)."""
    out = {}
    for label, given in configs:
        given = {k: v for k, v in given.items() if v is not None}
        try:
            settings, overrides = mpc_settings.node_settings(
                system_name, params_files, params, {**given, "derivatives": derivatives, "reference": reference})
        except InputError as exc:
            raise InputError(f"{label}: {exc}") from None
        kw = mpc_settings.mpc_keywords(settings, overrides)
        out[label] = {"solver": settings.solver, **kw}
    return out


def compare(system_name: str, configs, starts, duration: float, derivatives: str = "mujoco",
            reference: str = "hover", settle: int = SETTLE_SOLVES, params_files=(), params=()) -> dict:
    """``configs``: (label, {mpc_node parameter: value}) with ``solver`` and ``threads``; ``params_files``,
    ``params``: the base settings (``--params-file``, ``-p``)."""
    system = get_system(system_name)
    mpcs = {}
    for label, kw in keywords(system_name, configs, derivatives, reference, params_files, params).items():
        solver = kw.pop("solver")
        mpc, notes = mpc_settings.build(system, solver, kw)
        if notes:
            raise RuntimeError(f"{label}: {notes[0]}")
        mpc.warmup()
        mpcs[label] = mpc
    ref_obj = None if reference == "hover" else make_reference(system, reference)
    logs = {label: {"solve_ms": [], "settled_ms": [], "iters": 0, "phase_ms": Counter(), "fallbacks": 0,
                    "recycled": 0, "recycled_first": 0,
                    "reasons": Counter(), "refreshes": 0, "predicted": 0, "costs": [], "success": 0, "tracking_rms": []}
            for label, _ in configs}
    for i, x0 in enumerate(starts):
        for label, _ in configs:
            records, metrics, cost = run_one(system, mpcs[label], x0, duration, ref_obj)
            log = logs[label]
            log["settled_ms"] += [r.solve_ms for r in records[settle:]]
            for r in records:
                log["solve_ms"].append(r.solve_ms)
                log["iters"] += r.iterations
                log["phase_ms"].update(r.timings_ms)
                log["fallbacks"] += r.fallbacks
                log["recycled"] += r.recycled_fallbacks
                log["recycled_first"] += r.recycled_first
                log["predicted"] += r.predicted_iterations
                log["refreshes"] += int(r.refresh)
                for reason in r.fallback_reasons:
                    log["reasons"][reason.split(" (")[0][:70]] += 1
            log["costs"].append(cost)
            log["success"] += int(metrics.get("success", False))
            if "tracking_rms_error" in metrics:
                log["tracking_rms"].append(metrics["tracking_rms_error"])
        print(f"start {i + 1}/{len(starts)} done, load {load_average()}", file=sys.stderr)
    out = {}
    for label, kw in configs:
        log = logs[label]
        ms = np.array(log["solve_ms"])
        out[label] = {
            "threads": kw["threads"], "solver": kw["solver"], "solves": int(ms.size), "iterations": int(log["iters"]),
            "iterations_per_solve": log["iters"] / ms.size,
            "mean_ms_per_iteration": float(sum(log["phase_ms"].values()) / log["iters"]),
            "phase_ms_per_iteration": {k: v / log["iters"] for k, v in log["phase_ms"].items()},
            "solve_s_total": float(ms.sum() / 1e3), "solve_ms_median": float(np.median(ms)),
            "solve_ms_p99": float(np.percentile(ms, 99)),
            "solve_ms_p99_settled": float(np.percentile(log["settled_ms"], 99)) if log["settled_ms"] else float("nan"),
            "fallbacks": int(log["fallbacks"]),
            "fallbacks_per_iteration": log["fallbacks"] / log["iters"], "recycled_steps": int(log["recycled"]),
            "recycled_first_solves": int(log["recycled_first"]),
            "exact_fallbacks_per_iteration": (log["fallbacks"] - log["recycled"]) / log["iters"],
            "refreshes": int(log["refreshes"]),
            "predicted_iterations": int(log["predicted"]), "fallback_reasons": dict(log["reasons"]),
            "costs": log["costs"], "success": int(log["success"]), "starts": len(starts),
            "tracking_rms": log["tracking_rms"]}
    for label, row in out.items():
        base = out.get(f"ilqr t{row['threads']}")
        if base is None:
            continue
        row["speedup_per_iteration"] = base["mean_ms_per_iteration"] / row["mean_ms_per_iteration"]
        row["speedup_total"] = base["solve_s_total"] / row["solve_s_total"]
        ratios = np.array(row["costs"]) / np.array(base["costs"])
        row["cost_ratio_worst"] = float(ratios.max())
        row["cost_ratio_total"] = float(np.sum(row["costs"]) / np.sum(base["costs"]))
        row["iteration_ratio"] = row["iterations_per_solve"] / base["iterations_per_solve"]
        if row["tracking_rms"]:
            row["tracking_rms_ratio"] = float(np.mean(row["tracking_rms"]) / np.mean(base["tracking_rms"]))
    return out


def summary_lines(out: dict) -> list:
    lines = [f"{'config':26s} {'ms/iter':>8s} {'x':>6s} {'total s':>8s} {'x':>6s} {'p50':>7s} {'p99':>7s} "
             f"{'p99/p50':>7s} {'settled':>7s} {'it/sol':>6s} {'fb/it':>7s} {'exfb/it':>7s} {'refr':>5s} {'cost worst':>10s} "
             f"{'cost tot':>9s} ok"]
    for label, r in out.items():
        lines.append(f"{label:26s} {r['mean_ms_per_iteration']:8.3f} {r.get('speedup_per_iteration', 1):6.2f} "
                     f"{r['solve_s_total']:8.3f} {r.get('speedup_total', 1):6.2f} {r['solve_ms_median']:7.2f} "
                     f"{r['solve_ms_p99']:7.2f} {r['solve_ms_p99'] / r['solve_ms_median']:7.2f} "
                     f"{r['solve_ms_p99_settled'] / r['solve_ms_median']:7.2f} "
                     f"{r['iterations_per_solve']:6.3f} {r['fallbacks_per_iteration']:7.4f} "
                     f"{r['exact_fallbacks_per_iteration']:7.4f} {r['refreshes']:5d} "
                     f"{r.get('cost_ratio_worst', 1):10.5f} {r.get('cost_ratio_total', 1):9.5f} "
                     f"{r['success']}/{r['starts']}")
        if r["fallback_reasons"]:
            reasons = sorted(r["fallback_reasons"].items(), key=lambda kv: -kv[1])
            lines.append("    fallbacks: " + "; ".join(f"{n} x {k}" for k, n in reasons))
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--system", default="quadrotor", choices=SYSTEMS)
    ap.add_argument("--derivatives", default=None,
                    help="mpc_node's derivatives of every configuration (default: -p's or the params file's, else "
                         "mujoco)")
    ap.add_argument("--starts", type=int, default=4, help="closed-loop starts: the scenario start, then held-out ones")
    ap.add_argument("--seed", type=int, default=12345,
                    help="seed of the held-out quadrotor starts (training data uses seed 0; bench tf defaults to 1)")
    ap.add_argument("--duration", type=float, default=0.0, help="s per run (0: the system's scenario length)")
    ap.add_argument("--threads", type=int, nargs="+", default=[1])
    ap.add_argument("--refresh", type=int, nargs="+", default=[5], help="tf_refresh_every values for iLQR-TF")
    ap.add_argument("--model-path", default=None)
    ap.add_argument("--reference", default=None, choices=REFERENCES,
                    help="default: -p's or the params file's, else hover")
    ap.add_argument("--solvers", nargs="+", default=["ilqr", "ilqr_tf"])
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="mpc_node parameters of every iLQR-TF configuration")
    ap.add_argument("--variant", nargs="*", default=[], metavar="NAME:KEY=VALUE,...",
                    help="iLQR-TF configurations by name (instead of --refresh), each key an mpc_node parameter, "
                         "e.g. r0:tf_refresh_every=0")
    ap.add_argument("--exact-variant", nargs="*", default=[], metavar="NAME:KEY=VALUE,...",
                    help="exact-iLQR configurations beside the plain one, e.g. rec2:recycle_every=2")
    mpc_settings.add_arguments(ap, "of every configuration (a task file's mpc: first)")
    ap.add_argument("--settle", type=int, default=SETTLE_SOLVES,
                    help="solves of each start left out of the settled p99")
    ap.add_argument("--json", default=None, help="write the results here")
    args = ap.parse_args(argv)
    if args.settle < 0:
        ap.error(f"--settle must be >= 0, got {args.settle}")
    from quattro_ros.bench.tf import closed_loop_starts
    system = get_system(args.system)
    try:
        owned = {"solver": "--solvers", "threads": "--threads"}
        if not args.variant:
            owned["tf_refresh_every"] = "--refresh, or a --variant"
        base, given = mpc_settings.node_settings(args.system, args.params_file, args.params, owned=owned)
        args.derivatives = args.derivatives or (base.derivatives if "derivatives" in given else "mujoco")
        args.reference = args.reference or base.reference
        configs = configurations(args.threads, args.refresh, args.model_path,
                                 mpc_settings.assignments(args.set, "--set"), args.solvers,
                                 [parse_variant(v) for v in args.variant], [parse_variant(v) for v in args.exact_variant])
        keywords(args.system, configs, args.derivatives, args.reference, args.params_file, args.params)
    except InputError as exc:
        ap.error(str(exc))
    starts = np.vstack([system.start[None], closed_loop_starts(args.system, args.seed, max(args.starts - 1, 1))])
    starts = starts[:args.starts]
    load0, t0 = load_average(), time.time()
    out = compare(args.system, configs, starts, args.duration or system.scenario_s, args.derivatives,
                  args.reference, args.settle, args.params_file, args.params)
    print(f"# {args.system} {args.derivatives} {args.reference}, {len(starts)} starts x "
          f"{args.duration or system.scenario_s} s; load {load0} -> {load_average()}; {time.time() - t0:.0f} s wall")
    print("\n".join(summary_lines(out)))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"args": vars(args), "load": [load0, load_average()], "results": out}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
