"""``quattro bench graph``: what the ROS graph costs on top of the solver.

1. Graph overhead (lockstep, cart-pole, exact iLQR): for every control period
   the simulator times state published -> command received (sim -> MPC ->
   blender -> sim, plus sim -> blender); the MPC node records the solve time
   of the same state (one solve per state in lockstep, so the samples pair up
   one to one) and the overhead is the round trip minus that solve. p50 / p99
   over ``OVERHEAD_SAMPLES`` periods. Measured twice: the three nodes alone
   (the target's case; the records come from the nodes' ``record_path``
   files), and with ``quattro launch``'s monitor subscribed to state, command,
   ``mpc/cost`` and ``mpc/command`` as well: a fourth process woken four times
   a period, on a 2-core machine a visible share of the latency.
2. Sustained closed loop in realtime mode at 100 Hz for ``duration`` s: the
   cart-pole with iLQR-TF (the shipped model; exact iLQR with a note if it is
   absent) and the quadrotor with exact iLQR (control every 10 MuJoCo steps of
   1 ms = 100 Hz, instead of its default 50 Hz). Missed control periods = periods in
   which no new command reached the simulator; CPU per node from
   ``/proc/<pid>/stat`` (utime + stime over the run's wall time, % of one core).
3. MuJoCo finite-difference derivatives (``-p derivatives:=mujoco``, each system's
   ``config/*_mujoco.yaml``) in realtime for ``duration`` s at the systems' own rates (cart-pole
   100 Hz, quadrotor 50 Hz): exact iLQR and iLQR-TF, each recycling derivatives at every solve, and
   plain exact iLQR, with missed periods, solve p50 / p99, exact fallbacks and the final state error.
4. The launch check: ``quattro launch cartpole --json`` with its defaults
   (realtime, 10 s) as a subprocess: did its JSON say the pole came up within 5 s.

``--graph-parts`` runs some of these (overhead, sustained, mujoco, launch); the parts not run
are taken from the saved ``graph.json`` of ``--out-dir``, each part keeping the stamp (code
version, UTC, load) of the run that measured it.

The realtime duration: ``--graph-duration`` where ``quattro bench`` offers it,
else ``QUATTRO_BENCH_GRAPH_DURATION``, else 120 s; or run this module directly:
``python -m quattro_ros.bench.graph --duration 20 [--out FILE]``.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from quattro_ros.tools.launch import NODES, Graph

OVERHEAD_SAMPLES = 5000   # the p99 of 1,200 samples rests on 12 of them: too few for a steady figure
DEFAULT_DURATION = 120.0
CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process (and its reaped children) in s, from /proc/<pid>/stat."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    # fields[0] is state (field 3); utime, stime, cutime, cstime are fields 14..17
    return sum(int(v) for v in fields[11:15]) / CLK_TCK


def _pct(a, q) -> float:
    return float(np.percentile(a, q)) if len(a) else float("nan")


def graph_overhead(samples: int = OVERHEAD_SAMPLES, tmp: Path | None = None, monitor: bool = False,
                   middleware: str = "dds") -> dict:
    import tempfile
    tmp = Path(tmp or tempfile.mkdtemp(prefix="bench-graph-"))
    sim_rec, mpc_rec = tmp / "sim.npz", tmp / "mpc.npz"
    duration = samples * 0.01
    g = Graph("cartpole", "lockstep", ["solver:=ilqr", f"sim_node:record_path:={sim_rec}",
                                       f"mpc_node:record_path:={mpc_rec}"], duration=duration, log_dir=tmp / "logs",
              monitor=monitor, middleware=middleware)
    t0 = time.monotonic()
    try:
        g.start()
        g.wait_for(lambda: g.exit_codes["sim_node"] == [0], 600, "the overhead run")
        wall = time.monotonic() - t0
    finally:
        g.stop()
    rt = np.load(sim_rec)["latency_ms"]
    solve = np.load(mpc_rec)["solve_ms"]
    callback = np.load(mpc_rec)["callback_ms"]
    n = min(len(rt), len(solve))
    overhead = rt[:n] - solve[:n]
    return {"samples": int(n), "round_trip_ms_p50": _pct(rt[:n], 50), "round_trip_ms_p99": _pct(rt[:n], 99),
            "solve_ms_p50": _pct(solve[:n], 50), "solve_ms_p99": _pct(solve[:n], 99),
            "mpc_callback_ms_p50": _pct(callback[:n], 50),
            "overhead_ms_p50": _pct(overhead, 50), "overhead_ms_p99": _pct(overhead, 99),
            "overhead_ms_max": float(overhead.max()) if n else float("nan"), "wall_s": wall, "monitor": monitor,
            "middleware": middleware}


def sustained(system: str, solver: str, duration: float, extra=(), middleware: str = "dds") -> dict:
    g = Graph(system, "realtime", [f"solver:={solver}", *extra], duration=duration, middleware=middleware)
    try:
        g.start()
        g.wait_for(lambda: g.sim_time() >= 0, 300, "the first state")
        t_start = time.monotonic()
        cpu0 = {n: cpu_seconds(p.pid) for n, p in g.procs.items()}
        g.wait_for(lambda: g.sim_time() >= duration - 1e-6, duration * 3 + 60, "the realtime run")
        wall = time.monotonic() - t_start
        cpu = {n: cpu_seconds(p.pid) - cpu0[n] for n, p in g.procs.items() if n in cpu0}
        time.sleep(0.6)                                   # the last diagnostics
        summary = g.summary()
        sim, mpc = g.diag("sim_node"), g.diag("mpc_node")
    finally:
        g.stop()
    steps = int(sim.get("steps", 0)) or 1
    return {"system": system, "solver": solver, "middleware": middleware, "rate_hz": round(steps / duration),
            "duration_s": duration, "wall_s": wall, "params": list(extra),
            "iterations_mean": mpc.get("iterations_mean"), "fallbacks": mpc.get("fallbacks"),
            "recycled_steps": mpc.get("recycled_steps"),
            "periods": steps, "missed_periods": int(sim.get("missed_periods", 0)),
            "missed_pct": 100.0 * int(sim.get("missed_periods", 0)) / steps,
            "overruns": int(sim.get("overruns", 0)),
            "cpu_pct": {n: 100.0 * c / wall for n, c in cpu.items()},
            "solve_ms_p50": float(mpc.get("solve_ms_p50", "nan")), "solve_ms_p99": float(mpc.get("solve_ms_p99", "nan")),
            "backend": mpc.get("backend"), "backend_status": mpc.get("backend_status"),
            "backend_error": mpc.get("backend_error"),
            "success": summary.get("success"), "final_state_error": summary.get("final_state_error"),
            "crashed": summary.get("crashed")}


def launch_check(duration: float = 10.0) -> dict:
    """``quattro launch cartpole --json`` with its defaults, as a user runs it; reads its JSON summary."""
    import json
    import subprocess
    import sys
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}     # its own empty random domain
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "quattro_ros.cli", "launch", "cartpole", "--json",
                           "--duration", f"{duration:g}"], env=env, capture_output=True, text=True,
                          timeout=duration * 3 + 180)
    wall = time.monotonic() - t0
    try:
        s = json.loads(proc.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return {"exit_code": proc.returncode, "success": False, "pole_up_within_5s": False, "wall_s": wall,
                "settle_time_s": None, "solver": None, "backend": None, "start_wall_s": float("nan"),
                "error": proc.stderr[-2000:]}
    return {"exit_code": proc.returncode, "wall_s": wall, "start_wall_s": wall - duration,
            "success": s.get("success"), "pole_up_within_5s": s.get("pole_up_within_5s"),
            "settle_time_s": s.get("settle_time_s"), "final_state_error": s.get("final_state_error"),
            "solver": s["solve"]["solver"], "backend": s["solve"]["backend"],
            "backend_status": s["solve"]["backend_status"], "crashed": s.get("crashed")}


def _duration(args) -> float:
    """``args.graph_duration`` (``quattro bench --graph-duration``, this module's ``--duration``), else
    ``QUATTRO_BENCH_GRAPH_DURATION``, else 120 s. ``args.duration`` is not read: a ``--duration`` of
    another suite must not set this one."""
    value = getattr(args, "graph_duration", None)
    if value is None:
        value = os.environ.get("QUATTRO_BENCH_GRAPH_DURATION") or DEFAULT_DURATION
    value = float(value)
    if not value > 0:
        raise ValueError(f"the graph benchmark's realtime duration must be > 0 s, got {value}")
    return value


PARTS = ("overhead", "sustained", "mujoco", "launch")
# MuJoCo derivatives, per system at its own rate: exact iLQR and iLQR-TF, each recycling derivatives at every
# solve, and plain exact iLQR. Every row names its solver and recycling itself, so a row stays what it says
# when the overlay's default solver changes.
MUJOCO_RUNS = (("cartpole", "ilqr", ["recycle_every:=1"]), ("cartpole", "ilqr_tf", ["recycle_every:=1"]),
               ("cartpole", "ilqr", ["recycle_every:=0"]),
               ("quadrotor", "ilqr", ["recycle_every:=1"]),
               ("quadrotor", "ilqr_tf", ["recycle_every:=1", "recycle_steps:=2"]),   # as the README runs it
               ("quadrotor", "ilqr", ["recycle_every:=0"]))


def measure(parts, mws, duration: float) -> dict:
    """The rows of ``parts`` (the middlewares side by side within each); every row carries its own stamp:
    the code version, UTC start and end, and the 1-minute load at both."""
    from quattro_ros.bench.benchmarks_md import stamp_end, stamp_start
    from quattro_ros.network.checkpoint import code_version
    code = code_version()

    def stamped(fn, *a, **kw):
        stamp = stamp_start(code)
        return {**fn(*a, **kw), **stamp_end(stamp)}

    out = {}
    for part in parts:
        if part == "overhead":
            rows = []
            for mw in mws:
                rows += [dict(stamped(graph_overhead, middleware=mw), label="the three nodes (lockstep)"),
                         dict(stamped(graph_overhead, monitor=True, middleware=mw),
                              label="plus the launcher's monitor on 4 topics")]
        elif part == "sustained":
            rows = []
            for mw in mws:
                rows += [stamped(sustained, "cartpole", "ilqr_tf", duration, middleware=mw),
                         stamped(sustained, "quadrotor", "ilqr", duration, ["sim_node:control_every:=10"],
                                 middleware=mw)]
        elif part == "mujoco":
            rows = [stamped(sustained, system, solver, duration, ["derivatives:=mujoco", *extra], middleware=mw)
                    for mw in mws for system, solver, extra in MUJOCO_RUNS]
        else:
            rows = [dict(stamped(launch_check), middleware=os.environ.get("QUATTRO_MIDDLEWARE", "dds"))]
        out[part] = rows
    return out


def merge(saved: dict, fresh: dict) -> dict:
    """``fresh``'s rows, and the saved rows of each part for the middlewares this run did not measure."""
    out = {}
    for part in PARTS:
        if part not in saved and part not in fresh:
            continue
        measured = {r.get("middleware") for r in fresh.get(part, [])}
        out[part] = [r for r in saved.get(part, []) if r.get("middleware") not in measured] + fresh.get(part, [])
    return out


def saved_parts(path: Path) -> dict:
    """The rows per part of an earlier ``graph.json`` (``{}`` when there is none or it predates parts)."""
    import json
    try:
        parts = json.loads(path.read_text()).get("results", {}).get("parts", {})
    except (OSError, ValueError):
        return {}
    return {k: v for k, v in parts.items() if k in PARTS and isinstance(v, list)}


def stamp_line(rows) -> str:
    """Which run measured the rows: per middleware, the code version, the UTC span and the load."""
    spans = {}
    for mw in dict.fromkeys(r.get("middleware") for r in rows):
        own = [r for r in rows if r.get("middleware") == mw]
        first, last = own[0], own[-1]
        if "utc_start" in first:
            text = (f"{first['run']}, {first['utc_start']} to {last['utc_end'][11:]} UTC, "
                    f"load {first['load_start']} -> {last['load_end']}")
        else:
            text = first.get("run")        # a row from before rows were stamped, described in words
        if text:
            spans.setdefault(text, []).append(mw)
    return ("Measured on " + "; ".join(f"{', '.join(mws)}: {text}" for text, mws in spans.items()) + ".") \
        if spans else ""


def fallback_cell(r: dict) -> str:
    """Rejected predictions, and how many of them recycled derivatives answered without an exact iteration."""
    if r.get("fallbacks") is None:
        return "-"
    return f"{r['fallbacks']} ({r.get('recycled_steps') or 0})"


def sustained_table(rows) -> str:
    from quattro_ros.markdown import table
    return table(["system", "middleware", "solver (backend)", "-p", "rate Hz", "periods", "missed %", "overruns",
                  "solve ms p50 / p99", "iters/solve", "fallbacks (recycled)", "CPU sim / mpc / blender %",
                  "final state error", "success"],
                 [(r["system"], r["middleware"], f"{r['solver']} ({r['backend']})",
                   " ".join(f"`{a}`" for a in [f"solver:={r['solver']}", *r.get("params", [])]), r["rate_hz"],
                   r["periods"],
                   f"{r['missed_pct']:.2f}", r["overruns"], f"{r['solve_ms_p50']:.3f} / {r['solve_ms_p99']:.3f}",
                   r.get("iterations_mean") or "-", fallback_cell(r),
                   " / ".join(f"{r['cpu_pct'].get(n, float('nan')):.0f}" for n in NODES),
                   f"{r['final_state_error']:.1e}" if r.get("final_state_error") is not None else "-", r["success"])
                  for r in rows])


def markdown(parts: dict, mws) -> str:
    from quattro_ros.markdown import table
    body = ("## ROS graph\n\n`quattro bench graph`: the three nodes as processes on each middleware "
            f"({', '.join(mws)}; loopback). Overhead = simulator-timed round trip state -> command minus the MPC's "
            "solve time of the same state (lockstep, exact iLQR, one pair per control period). The first row is the "
            "graph alone; the second adds `quattro launch`'s monitor, a fourth process subscribed to state, command, "
            "mpc/cost and mpc/command (what any recorder or echo on those topics costs the loop on this "
            "2-core machine). Each part below names the run that measured it (`--graph-parts` re-runs some).")
    if "overhead" in parts:
        o = parts["overhead"]
        body += "\n\n" + table(
            ["measurement", "middleware", "samples", "round trip ms p50 / p99", "solve ms p50 / p99",
             "overhead ms p50 / p99"],
            [(r["label"], r["middleware"], r["samples"], f"{r['round_trip_ms_p50']:.3f} / {r['round_trip_ms_p99']:.3f}",
              f"{r['solve_ms_p50']:.3f} / {r['solve_ms_p99']:.3f}",
              f"{r['overhead_ms_p50']:.3f} / {r['overhead_ms_p99']:.3f}") for r in o]) + "\n\n" + stamp_line(o)
    if "sustained" in parts:
        p = parts["sustained"]
        body += (f"\n\nSustained realtime closed loop at 100 Hz (the quadrotor's control every 10 MuJoCo steps "
                 f"instead of 20), analytic derivatives, {p[0]['duration_s']:g} s each (CPU: % of one core):\n\n"
                 + sustained_table(p) + "\n\n" + stamp_line(p))
    if "mujoco" in parts:
        p = parts["mujoco"]
        body += (f"\n\nMuJoCo finite-difference derivatives (`-p derivatives:=mujoco`, which reads "
                 f"`config/<system>_mujoco.yaml`), realtime at each system's own rate, {p[0]['duration_s']:g} s "
                 "each: exact iLQR and iLQR-TF, each recycling the last solve's derivatives at every solve, "
                 "and plain exact iLQR (`-p` gives each row's settings over the overlay's: both solvers with "
                 "`tf_confirm: true` for iLQR-TF, and on the quadrotor chord steps, `recycle_steps: 3` (iLQR-TF 2), "
                 "and forward differences, `fd_scheme: forward`):\n\n" + sustained_table(p)
                 + "\n\n" + stamp_line(p))
    if "launch" in parts:
        c = parts["launch"][-1]
        body += (f"\n\nLaunch check (`quattro launch cartpole`, defaults, 10 s): pole up within 5 s: "
                 f"**{c['pole_up_within_5s']}** (settled at {c['settle_time_s']} s, {c['solver']} / "
                 f"{c['backend']}, {c['wall_s']:.1f} s wall for the 10 s run, exit {c['exit_code']}). "
                 + stamp_line(parts["launch"]))
    return body


def run_suite(args) -> dict:
    from quattro_ros.assembly.factory import default_model_path
    from quattro_ros.bench.faults import middlewares
    duration = _duration(args)
    parts = getattr(args, "graph_parts", None) or PARTS
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        raise ValueError(f"unknown graph part(s) {unknown}; choose from {', '.join(PARTS)}")
    mws = getattr(args, "middlewares", None) or middlewares()
    merged = merge(saved_parts(Path(getattr(args, "out_dir", "bench_results")) / "graph.json"),
                   measure(parts, mws, duration))
    model = default_model_path("cartpole")
    shipped = {"path": str(model), "present": (model / "model.safetensors").exists()}
    body = markdown(merged, list(dict.fromkeys(r["middleware"] for rows in merged.values() for r in rows)) or mws)
    body += (f"\n\nCart-pole iLQR-TF model: {shipped['path']} "
             + ("(shipped)." if shipped["present"] else "(absent: exact iLQR ran instead)."))
    return {"results": {"parts": merged, "duration_s": duration, "cartpole_model": shipped}, "markdown": body}


def main(argv=None) -> int:
    import argparse
    import json
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", "--graph-duration", dest="graph_duration", type=float, default=None,
                   help="realtime run seconds (default: $QUATTRO_BENCH_GRAPH_DURATION, else 120)")
    p.add_argument("--out", default=None, help="write the JSON here")
    p.add_argument("--graph-parts", nargs="+", choices=PARTS, default=None, help="the parts to run (default all)")
    args = p.parse_args(argv)
    out = run_suite(args)
    print(out["markdown"])
    if args.out:
        Path(args.out).write_text(json.dumps(out["results"], indent=2, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
