"""``quattro bench soak --minutes N``: the cart-pole graph for a long time; does anything grow?

The cart-pole graph (iLQR-TF, the torch backend, the shipped model) in realtime at
100 Hz for ``minutes`` on each middleware. Each node's resident memory (VmRSS)
is sampled once a minute, and so is the simulator's count of missed periods
(so a bad minute shows as one); overruns and rejected messages come from the
nodes' diagnostics at the end. Growth is measured from the first
minute's sample (imports, JIT caches and DDS discovery settle in the first
minute) to the last; each row says the load average at its start and end (a row can be re-run alone:
``--middlewares rclpy`` keeps the saved rows of the others). Targets: growth under ``GROWTH_TARGET_PCT`` %, missed
periods under ``MISSED_TARGET_PCT`` %.
"""
from __future__ import annotations

import sys
import time

from quattro_ros.bench.faults import middlewares
from quattro_ros.bench.benchmarks_md import load_average
from quattro_ros.tools.launch import NODES, Graph

GROWTH_TARGET_PCT = 5.0
MISSED_TARGET_PCT = 0.1
SAMPLE_S = 60.0


def rss_kb(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for pid {pid}")


def soak(middleware: str, minutes: float, sample_s: float = SAMPLE_S) -> dict:
    duration = minutes * 60.0
    load0 = load_average()
    g = Graph("cartpole", "realtime", ["solver:=ilqr_tf", "inference_backend:=torch"], duration=0.0,
              middleware=middleware)
    samples = []                       # (wall s since the first state, {node: kB})
    missed = []                        # the simulator's missed periods, cumulative, at each sample
    try:
        g.start()
        g.wait_for(lambda: g.sim_time() >= 0, 300, "the first state")
        t0 = time.monotonic()
        while True:
            elapsed = time.monotonic() - t0
            samples.append((elapsed, {n: rss_kb(p.pid) for n, p in g.procs.items()}))
            missed.append(int(g.diag("sim_node").get("missed_periods", 0)))
            print(f"soak {middleware}: {elapsed / 60:.1f} min, RSS kB {samples[-1][1]}, missed periods {missed[-1]}",
                  file=sys.stderr, flush=True)
            if elapsed >= duration:
                break
            g.wait_for(lambda: time.monotonic() - t0 >= min(duration, elapsed + sample_s), sample_s * 2 + 60,
                       "the next memory sample")
        summary = g.summary()
        sim, mpc = g.diag("sim_node"), g.diag("mpc_node")
    finally:
        g.stop()
    first = next((s for s in samples if s[0] >= sample_s - 1.0), samples[0])[1]
    last = samples[-1][1]
    steps = int(sim.get("steps", 0)) or 1
    per_sample = [b - a for a, b in zip([0] + missed, missed + [int(sim.get("missed_periods", 0))])]
    return {"middleware": middleware, "minutes": minutes, "samples": samples, "load": f"{load0} / {load_average()}",
            "rss_kb_first_minute": first, "rss_kb_end": last,
            "growth_pct": {n: 100.0 * (last[n] - first[n]) / first[n] for n in NODES if n in first and n in last},
            "periods": steps, "missed_periods": int(sim.get("missed_periods", 0)),
            "missed_pct": 100.0 * int(sim.get("missed_periods", 0)) / steps, "missed_per_sample": per_sample,
            "overruns": int(sim.get("overruns", 0)),
            "rejected": summary.get("rejected"), "solves": mpc.get("solves"), "backend": mpc.get("backend"),
            "success": summary.get("success"), "final_state_error": summary.get("final_state_error"),
            "crashed": summary.get("crashed")}


def saved_results(out_dir) -> list[dict]:
    """Rows of an earlier soak run (``out_dir/soak.json``), so that one middleware can be soaked at a time."""
    import json
    from pathlib import Path
    try:
        return json.loads((Path(out_dir) / "soak.json").read_text())["results"]
    except (OSError, ValueError, KeyError):
        return []


def run_suite(args) -> dict:
    from quattro_ros.markdown import table
    minutes = getattr(args, "minutes", None) or 30.0
    new = [soak(mw, minutes) for mw in (getattr(args, "middlewares", None) or middlewares())]
    ran = {r["middleware"] for r in new}
    results = [r for r in saved_results(getattr(args, "out_dir", "bench_results")) if r["middleware"] not in ran] + new
    rows = [(r["middleware"], f"{r['minutes']:g}", r.get("load", ""), r["periods"], f"{r['missed_pct']:.3f}",
             max(r["missed_per_sample"]) if r.get("missed_per_sample") else "-", r["overruns"],
             " / ".join(f"{r['rss_kb_first_minute'][n] / 1024:.1f} -> {r['rss_kb_end'][n] / 1024:.1f}" for n in NODES),
             " / ".join(f"{r['growth_pct'][n]:+.2f}" for n in NODES),
             sum(v or 0 for v in (r["rejected"] or {}).values()), r["backend"], r["success"])
            for r in results]
    body = (f"## Soak\n\n`quattro bench soak --minutes {minutes:g}`: the cart-pole graph (iLQR-TF, torch, the "
            "shipped model) in realtime at 100 Hz; resident memory of each node sampled every minute, growth "
            f"from the first minute's sample to the last (targets: growth < {GROWTH_TARGET_PCT:g} %, missed "
            f"periods < {MISSED_TARGET_PCT:g} %).\n\n"
            + table(["middleware", "minutes", "load avg start / end", "periods", "missed %", "worst minute missed",
                     "overruns",
                     "RSS MB sim / mpc / blender (1 min -> end)", "growth % sim / mpc / blender", "rejected",
                     "backend", "success"], rows))
    return {"results": results, "markdown": body}
