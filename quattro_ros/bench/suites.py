"""``quattro bench SUITE``: the benchmark suites. Each writes JSON to ``--out-dir`` and its
table to BENCHMARKS.md (with the machine it ran on). Timings are medians over many
calls, measured side by side in one process; compare ratios, not absolute times,
across machines.

Suites:
  iteration   time per iLQR iteration (median, p10, p90, phase split) for each system,
              derivative provider and solver, replaying one recorded closed-loop run
  correctness the foundation's acceptance sets: the cart-pole 21x21 grid and 100 quadrotor
              Latin-hypercube starts, exact iLQR in MuJoCo
  mpc         end-to-end MPC solve time of the paper's scenarios (cart-pole 15 s, quadrotor
              10 s / 500 solves), per solver and derivative provider
  robots      robots from their MJCF and a task file (``bench/robots.py``)
  chain       n-link chains of growing size: exact iLQR, chord steps and iLQR-TF, time per iteration
              against nv (``bench/chain.py``)
  generic     each built-in system (MuJoCo derivatives) beside its task file robots/<system>_mjcf.yaml
              in lockstep closed loops: the same cost (1 %) and time per iteration (10 %)
  dds_latency the DDS middleware's state -> command round trip, idle and busy (``bench/dds_latency.py``)
The other suites are modules of this package with a ``run_suite(args)``.

The suites that build MPCs of their own (``PARAMETER_SUITES``) take mpc_node's settings as their base:
``--params-file FILE`` and ``-p NAME:=VALUE``, read and checked by the node's table (``bench/mpc_settings.py``).
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from quattro_ros.systems import SYSTEMS, InputError, get_system
from quattro_ros.bench import mpc_settings
from quattro_ros.bench.benchmarks_md import load_average, machine, machine_line, write_section
from quattro_ros.bench.fpga_kernel import DEFAULT_WIDTHS
from quattro_ros.markdown import table
from quattro_ros.assembly.factory import is_task, resolve_system
from quattro_ros.evaluation.recorded_run import record_states

SUITES = ("iteration", "correctness", "mpc", "tf", "tracking", "graph", "faults", "soak", "fpga", "peers", "robots",
          "chain", "generic", "dds_latency")
TASK_SUITES = ("iteration", "robots", "peers")     # the suites that take task files in --systems
PARAMETER_SUITES = ("iteration", "correctness", "mpc", "tracking", "robots", "chain")   # ... and --params-file / -p
# mpc_node's parameters that the iteration and mpc suites set themselves, and how
OWNED = {"solver": "ilqr and ilqr_tf side by side", "derivatives": "--derivatives",
         "inference_backend": "--backends", "model_path": "every shipped model of the system"}
CORRECTNESS_OWNED = {"solver": "exact iLQR"}


def replay(mpc, xs, ts) -> dict:
    """Solve at every recorded state; per-iteration times and phase split per iteration."""
    return replay_side_by_side([mpc], xs, ts)[0]


REPLAY_BLOCK = 15


def replay_side_by_side(mpcs, xs, ts, block: int = REPLAY_BLOCK) -> list:
    """``replay`` for several controllers taking turns, ``block`` consecutive states each (each keeps
    its own warm start): a shared machine's drifting speed weighs on every configuration alike,
    while within a block a controller runs with its own data in the caches, as it would alone
    (turns of one state would charge the transformer's weights a cache refill at every solve)."""
    for mpc in mpcs:
        mpc.warmup()
        mpc.reset()
    logs = [{"per_it": [], "iters": [], "phases": [], "solve_ms": [], "fallbacks": 0} for _ in mpcs]
    for start in range(0, len(xs), block):
        for mpc, log in zip(mpcs, logs):
            for x, t in zip(xs[start:start + block], ts[start:start + block]):
                r = mpc.solve(x, t)
                log["per_it"].append(sum(r.timings_ms.values()) / r.iterations)
                log["iters"].append(r.iterations)
                log["phases"].append({k: v / r.iterations for k, v in r.timings_ms.items()})
                log["solve_ms"].append(r.solve_ms)
                log["fallbacks"] += r.fallbacks
    out = []
    for log in logs:
        per_it, iters, phases = np.array(log["per_it"]), np.array(log["iters"]), log["phases"]
        out.append({"median_ms": float(np.median(per_it)), "p10_ms": float(np.percentile(per_it, 10)),
                    "p90_ms": float(np.percentile(per_it, 90)),
                    "mean_ms": float(np.sum(per_it * iters) / np.sum(iters)),
                    "phase_ms": {k: float(np.mean([p[k] for p in phases])) for k in phases[0]},
                    "iterations_mean": float(np.mean(iters)), "solves": len(xs), "fallbacks": int(log["fallbacks"]),
                    "solve_ms_median": float(np.median(log["solve_ms"])),
                    "solve_ms_total": float(np.sum(log["solve_ms"]))})
    return out


def tf_configs(system_name: str, backends):
    """(label, backend, model_path) for each shipped model of the system and each backend."""
    from quattro_ros.assembly.factory import default_model_path
    base = default_model_path(system_name)
    out = []
    for path in sorted(base.parent.glob(f"{system_name}*")):
        if (path / "model_card.json").is_file():
            for b in backends:
                out.append((f"{path.name}/{b}", b, path))
    return out


def bench_iteration(args) -> dict:
    results = []
    for name in args.systems:
        base = mpc_settings.base_keywords(name, args, OWNED)
        xs, ts = record_states(name, args.solves, base)
        system = resolve_system(name)
        name = system.name
        for deriv in (["mujoco"] if is_task(system) else args.derivatives):    # a task robot's only model
            configs = [("ilqr", "ilqr", None, None)] + [
                (f"ilqr_tf {label}", "ilqr_tf", b, path) for label, b, path in tf_configs(name, args.backends)]
            labels, mpcs = [], []
            for label, solver, backend, path in configs:
                mpc, notes = mpc_settings.build(system, solver, base, derivatives=deriv, backend=backend or "torch",
                                                model_path=path)
                if notes:
                    print(f"skip {name}/{deriv}/{label}: {notes[0]}", file=sys.stderr)
                    continue
                labels.append(label)
                mpcs.append(mpc)
            for label, mpc, r in zip(labels, mpcs, replay_side_by_side(mpcs, xs, ts)):
                r.update(system=name, derivatives=deriv, solver=label, horizon=mpc.settings.horizon)
                results.append(r)
                print(f"{name:9s} {deriv:8s} {label:32s} {r['median_ms']:8.3f} ms/iter "
                      f"(p10 {r['p10_ms']:.3f}, p90 {r['p90_ms']:.3f}) iters {r['iterations_mean']:.2f}",
                      file=sys.stderr)
    # Speed-up of each row against exact iLQR with the same system and derivatives.
    def base_of(r):
        return next(b for b in results if b["system"] == r["system"] and b["derivatives"] == r["derivatives"]
                    and b["solver"] == "ilqr")

    for r in results:
        r["speedup_vs_ilqr"] = base_of(r)["median_ms"] / r["median_ms"]
        r["mean_speedup_vs_ilqr"] = base_of(r)["mean_ms"] / r["mean_ms"]
    rows = [(r["system"], r["horizon"], r["derivatives"], r["solver"], f"{r['median_ms']:.3f}",
             f"{r['p10_ms']:.3f} / {r['p90_ms']:.3f}", f"{r['mean_ms']:.3f} ({r['mean_speedup_vs_ilqr']:.2f}x)",
             " / ".join(f"{r['phase_ms'][k]:.3f}" for k in ("linearize", "backward", "predict", "forward")),
             f"{r['iterations_mean']:.2f}", f"{r['speedup_vs_ilqr']:.2f}x") for r in results]
    body = (f"## Time per iteration\n\n`quattro bench iteration --solves {args.solves}"
            f"{mpc_settings.parameter_text(args)}`: one recorded closed-loop "
            f"run per system, replayed through every configuration, the configurations taking turns of "
            f"{REPLAY_BLOCK} states (warm-started MPC solves, each configuration with its own warm start; "
            "time per iteration = solve time / iterations, median and p10 / p90 over the solves; the mean is "
            "all solve time over all iterations, which weighs in iLQR-TF's exact fallbacks and refresh solves "
            "at their full cost).\n\n"
            + table(["system", "T", "derivatives", "solver", "median ms/iter", "p10 / p90", "mean ms/iter (vs ilqr)",
                     "phases ms/iter: linearize / backward / predict / forward", "iters/solve", "vs ilqr"], rows))
    return {"results": results, "markdown": body}


def bench_correctness(args) -> dict:
    from sim_bridge.closed_loop import run_closed_loop
    from quattro_ros.control.policies import MPCPolicy
    from quattro_ros.tools.collect import cartpole_grid_starts, quadrotor_lhs_starts
    out = {}
    for name in args.systems:
        system = get_system(name)
        starts = cartpole_grid_starts() if name == "cartpole" else quadrotor_lhs_starts(100, seed=args.seed)
        mpc, _ = mpc_settings.build(system, "ilqr", mpc_settings.base_keywords(name, args, CORRECTNESS_OWNED))
        mpc.warmup()
        ok, worst, settle = 0, 0.0, []
        t0 = time.time()
        for x0 in starts:
            mpc.reset()
            run = run_closed_loop(system, MPCPolicy(mpc), x0, 5.0 if name == "cartpole" else 6.0,
                                  reference=mpc.reference)
            m = run.evaluate(name)
            ok += m["success"]
            worst = max(worst, m["final_state_error"])
            settle.append(m["settle_time_s"])
        out[name] = {"starts": len(starts), "success": int(ok), "worst_final_error": worst,
                     "settle_s_max": float(np.max(settle)), "settle_s_median": float(np.median(settle)),
                     "wall_s": time.time() - t0}
        print(name, out[name], file=sys.stderr)
    rows = [(k, v["starts"], v["success"], f"{v['settle_s_median']:.2f} / {v['settle_s_max']:.2f}",
             f"{v['worst_final_error']:.2e}") for k, v in out.items()]
    body = ("## Closed-loop correctness (exact iLQR in MuJoCo)\n\n`quattro bench correctness"
            f"{mpc_settings.parameter_text(args)}`: cart-pole from all "
            "441 grid starts (x, theta in [-0.5, 0.5], 5 s; success = |theta| < 0.01 rad and |x| < 0.05 m "
            "from some time <= 5 s on); quadrotor from 100 Latin-hypercube starts (seed "
            f"{args.seed}, 6 s; success = position error < 1 cm from some time <= 5 s on and mean error over the "
            "last second < 5 mm).\n\n"
            + table(["system", "starts", "successes", "settle s (median / max)", "worst final state error"], rows))
    return {"results": out, "markdown": body}


def bench_mpc(args) -> dict:
    from sim_bridge.closed_loop import run_closed_loop
    from quattro_ros.control.policies import MPCPolicy
    results = []
    for name in args.systems:
        system = get_system(name)
        base = mpc_settings.base_keywords(name, args, OWNED)
        configs = [("ilqr", "ilqr", None, None)] + [
            (f"ilqr_tf {label}", "ilqr_tf", b, path) for label, b, path in tf_configs(name, args.backends)]
        for deriv in args.derivatives:
            for label, solver, backend, path in configs:
                mpc, notes = mpc_settings.build(system, solver, base, derivatives=deriv, backend=backend or "torch",
                                                model_path=path)
                if notes:
                    continue
                mpc.warmup()
                run = run_closed_loop(system, MPCPolicy(mpc), system.start, system.scenario_s,
                                      reference=mpc.reference)
                ms = np.array([i["solve_ms"] for i in run.infos])
                its = np.array([i["iterations"] for i in run.infos])
                err = float(np.linalg.norm(run.x_final - system.x_goal))
                results.append({"system": name, "derivatives": deriv, "solver": label, "solves": int(ms.size),
                                "compute_s": float(ms.sum() / 1e3), "solve_ms_median": float(np.median(ms)),
                                "solve_ms_p99": float(np.percentile(ms, 99)), "iterations_mean": float(its.mean()),
                                "final_state_error": err,
                                "fallbacks": int(sum(i["fallbacks"] for i in run.infos))})
                print(results[-1], file=sys.stderr)
    rows = [(r["system"], r["derivatives"], r["solver"], r["solves"], f"{r['compute_s']:.3f}",
             f"{r['solve_ms_median']:.3f} / {r['solve_ms_p99']:.3f}", f"{r['iterations_mean']:.2f}",
             r["fallbacks"], f"{r['final_state_error']:.1e}") for r in results]
    body = (f"## MPC end to end\n\n`quattro bench mpc{mpc_settings.parameter_text(args)}`: the paper's scenarios "
            "in MuJoCo from the default start (cart-pole 15 s, a solve every 10 ms; quadrotor 10 s, a solve every 20 sim steps = 500 solves).\n\n"
            + table(["system", "derivatives", "solver", "solves", "total solve s", "solve ms median / p99",
                     "iters/solve", "fallbacks", "final error"], rows))
    return {"results": results, "markdown": body}


def configure(p):
    p.add_argument("suite", choices=SUITES)
    p.add_argument("--systems", nargs="+", default=None, metavar="SYSTEM",
                   help=f"built-in systems (default {' '.join(SYSTEMS)}); for the {' and '.join(TASK_SUITES)} "
                        "suites also task files (robots suite default: the showcase robots)")
    p.add_argument("--derivatives", nargs="+", default=["analytic", "mujoco", "fd"])
    p.add_argument("--backends", nargs="+", default=["torch", "onnxruntime"])
    p.add_argument("--solves", type=int, default=200, help="recorded states replayed per configuration")
    p.add_argument("--seed", type=int, default=1, help="seed of the quadrotor's held-out starts")
    p.add_argument("--starts", type=int, default=0,
                   help="closed-loop starts per system (0: the full sets; generic suite: 0 = 6)")
    p.add_argument("--duration", type=float, default=0.0,
                   help="generic suite: s per closed-loop run (0: the system's scenario length)")
    p.add_argument("--skip-closed-loop", action="store_true")
    widths = " ".join(f"{w},{i}" for w, i in DEFAULT_WIDTHS)
    p.add_argument("--widths", nargs="+", default=None, metavar="W,I",
                   help=f"fpga suite: ap_fixed widths to search (default {widths})")
    p.add_argument("--fpga-transport", default="emulate", choices=("emulate", "cosim"),
                   help="fpga suite: transport of the closed-loop sets (emulate: the bit-exact emulation)")
    p.add_argument("--confirm-starts", type=int, default=2,
                   help="fpga suite: starts per set re-run on the cosim transport and compared bit for bit")
    p.add_argument("--graph-duration", type=float, default=None, help="graph suite: seconds of sustained realtime")
    from quattro_ros.bench.graph import PARTS as GRAPH_PARTS
    p.add_argument("--graph-parts", nargs="+", choices=GRAPH_PARTS, default=None,
                   help="graph suite: the parts to run (default all; the others come from the saved graph.json)")
    p.add_argument("--middlewares", nargs="+", choices=("dds", "rclpy"), default=None,
                   help="graph, faults, soak suites: middlewares to run (default: dds, and rclpy where importable)")
    p.add_argument("--runs", type=int, default=5,
                   help="faults suite: runs per fault, middleware and load; tracking suite: laps per configuration")
    p.add_argument("--by-hand-runs", type=int, default=20,
                   help="faults suite: runs per middleware of the by-hand case (the README's three ros2 run lines, "
                        "blender stale_timeout 0.1 s, both cores busy, the MPC killed in its first seconds)")
    p.add_argument("--minutes", type=float, default=30.0, help="soak suite: minutes per middleware")
    from quattro_ros.bench.chain import COLLECT_STARTS, LINKS, TRAIN_MINUTES
    p.add_argument("--links", type=int, nargs="+", default=None,
                   help=f"chain suite: the chains' link counts (default {' '.join(map(str, LINKS))})")
    p.add_argument("--collect-starts", type=int, default=COLLECT_STARTS,
                   help="chain suite: starts of the data set of a chain that has no model yet")
    p.add_argument("--train-minutes", type=float, default=TRAIN_MINUTES,
                   help="chain suite: training time of a chain that has no model yet")
    p.add_argument("--retrain", action="store_true", help="chain suite: collect and train every chain's model anew")
    mpc_settings.add_arguments(p, f"of the {', '.join(PARAMETER_SUITES)} suites' MPCs")
    p.add_argument("--out-dir", default="bench_results")
    p.add_argument("--no-markdown", action="store_true", help="do not touch BENCHMARKS.md")


def check_systems(args) -> None:
    """Fill in the suite's default ``--systems``; only the ``TASK_SUITES`` take task files."""
    if args.systems is None:
        from quattro_ros.bench.robots import SHOWCASE
        args.systems = list(SHOWCASE) if args.suite == "robots" else list(SYSTEMS)
    others = [s for s in args.systems if s not in SYSTEMS]
    if others and args.suite not in TASK_SUITES:
        raise SystemExit(f"quattro bench {args.suite}: --systems takes {' or '.join(SYSTEMS)} (task files such as "
                         f"{others[0]} run in the {' and '.join(TASK_SUITES)} suites)")


def check_parameters(args) -> None:
    """``--params-file`` and ``-p`` only where the suite reads them; checked for every system before the
    suite runs (InputError: the node's message)."""
    if not (args.params_file or args.params):
        return
    if args.suite not in PARAMETER_SUITES:
        raise InputError(f"--params-file and -p set the MPCs of the {', '.join(PARAMETER_SUITES)} suites; "
                         "this suite does not take them")
    from quattro_ros.bench import chain, robots, tracking
    owned = {"iteration": OWNED, "correctness": CORRECTNESS_OWNED, "mpc": OWNED, "tracking": tracking.OWNED,
             "robots": robots.OWNED, "chain": chain.OWNED}[args.suite]
    systems = {"tracking": [tracking.SYSTEM],
               "chain": [str(chain.chain_task(n)) for n in args.links or chain.LINKS]}.get(args.suite, args.systems)
    for name in systems:
        mpc_settings.node_settings(name, args.params_file, args.params, owned=owned)


def run(args) -> int:
    check_systems(args)
    try:
        check_parameters(args)
    except InputError as exc:
        print(f"quattro bench {args.suite}: {exc}", file=sys.stderr)
        return 2
    suites = {"iteration": bench_iteration, "correctness": bench_correctness, "mpc": bench_mpc}
    if args.suite not in suites:
        from importlib import import_module
        fn = import_module(f"quattro_ros.bench.{args.suite}").run_suite
    else:
        fn = suites[args.suite]
    info = machine()
    info["load_start"] = load_average()
    t0 = time.time()
    out = fn(args)
    info["load_end"] = load_average()
    out.update(machine=info, wall_s=time.time() - t0, command="quattro bench " + " ".join(sys.argv[2:]))
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    md = out.pop("markdown")
    section = out.pop("section", args.suite)   # a suite's part with a section (and JSON) of its own
    (out_dir / f"{section}.json").write_text(json.dumps(out, indent=2, default=float))
    if not args.no_markdown:
        write_section(section, md + "\n\n" + machine_line(info))
    print(md)
    return 0
