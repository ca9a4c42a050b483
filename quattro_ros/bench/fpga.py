"""``quattro bench fpga``: the FPGA kernel without a board.

Per shipped model: C-simulation wall time per call (a SIMULATION on this CPU),
the fixed-point error of each width against torch (and whether the bit-exact
emulation transport reproduces the C simulation's bits on the same inputs),
the cycle and resource ESTIMATE of the latency-oriented build
(quattro_ros/inference/fpga/cycles.py; ``python hls/cycle_model.py``) beside
the paper's latencies.

Width search (the default models of each system): iLQR-TF with the fpga
backend in ap_fixed<W,I> on the acceptance sets of ``quattro bench tf`` (the
cart-pole 21x21 grid, 5 s; the 100 held-out quadrotor starts, 6 s; ``--starts
N`` draws N of them, 0 = the full sets), widths ascending, and the smallest
width at which both systems pass every start. The sets run on the
``--fpga-transport`` (default ``emulate``, the bit-exact emulation: the
fixed-point C simulation costs 20-110 ms per call); the first
``--confirm-starts`` starts of each set are re-run on the ``cosim`` transport
(the C simulation itself) and their trajectories compared bit for bit.

Every row (per-model result, width-search set) names the run that made it
(``runs``: the code version, command and machine of each invocation) and carries
its own UTC start and end and 1-minute load average at both; a run for some
systems or widths replaces only those rows of the saved ``fpga.json``.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from quattro_ros.bench.fpga_kernel import DEFAULT_WIDTHS, run_fpga_bench
from quattro_ros.bench.tf import CLOSED_LOOP_S, closed_loop, closed_loop_starts, shipped_models
from quattro_ros.bench.benchmarks_md import load_average, machine, machine_line, stamp_end, stamp_start, utc_now
from quattro_ros.markdown import table


SAFETY_NET_NOTE = ("Success includes the work of the safety net: an iteration whose predicted gains do not lower "
                   "the cost is redone with the exact backward pass (counted in 'fallbacks to exact'), so success "
                   "alone does not rank the widths; the closed-loop cost column (sum over the set, same starts for "
                   "every width) shows what a narrow width costs.")


def parse_widths(text) -> tuple:
    """"12,5 16,6" or ["12,5", "16,6"] -> ((12, 5), (16, 6)), sorted by width then integer bits."""
    items = text.split() if isinstance(text, str) else list(text)
    out = []
    for item in items:
        w, i = (int(v) for v in str(item).split(","))
        if not 0 < i < w <= 32:
            raise ValueError(f"width {item!r}: need 0 < I < W <= 32")
        out.append((w, i))
    return tuple(sorted(set(out)))


def label(width) -> str:
    return f"ap_fixed<{width[0]},{width[1]}>"


def width_passes(per_system: dict) -> bool:
    """Every system ran and succeeded from every one of its starts."""
    return bool(per_system) and all("error" not in r and r["starts"] > 0 and r["success"] == r["starts"]
                                    for r in per_system.values())


def smallest_passing(results: dict):
    """``results``: {(W, I): {system: {"success", "starts"}}} -> the narrowest passing (W, I), or None."""
    passing = [w for w, per_system in results.items() if width_passes(per_system)]
    return min(passing) if passing else None


# "Keeps iLQR-TF quality": against the widest width searched, the closed-loop cost may rise by at
# most COST_TOL and the fallbacks to exact iLQR by at most FALLBACK_TOL (relative).
COST_TOL, FALLBACK_TOL = 0.01, 0.10


def keeps_quality(r: dict, ref: dict) -> bool:
    return (r["success"] == r["starts"] and r["cost_total"] <= (1 + COST_TOL) * ref["cost_total"]
            and r["fallbacks"] <= (1 + FALLBACK_TOL) * ref["fallbacks"])


def smallest_keeping_quality(results: dict):
    """The narrowest (W, I) at which every system passes and keeps iLQR-TF quality (``keeps_quality``)
    against the widest width that ran for it, or None."""
    refs = {}
    for w in sorted(results):
        for name, r in results[w].items():
            if "error" not in r:
                refs[name] = r
    good = [w for w, per_system in results.items()
            if width_passes(per_system) and all(keeps_quality(r, refs[name]) for name, r in per_system.items())]
    return min(good) if good else None


def width_set(system_name: str, model_path, width, starts, transport: str, confirm: int) -> dict:
    """The acceptance set at one width on ``transport``; the first ``confirm`` starts again on cosim."""
    options = {"fpga_transport": transport, "number_type": "fixed", "fixed_width": width[0],
               "fixed_int_bits": width[1]}
    per_start, kept, counts = [], {}, {"iterations": 0, "predicted": 0}

    def record(_solver, index, run, m):
        per_start.append({"start": [float(v) for v in starts[index]], "success": bool(m["success"]),
                          "final_state_error": m["final_state_error"]})
        counts["iterations"] += sum(i["iterations"] for i in run.infos)
        counts["predicted"] += sum(i["predicted_iterations"] for i in run.infos)
        if index < confirm:
            kept[index] = (run.X.copy(), run.U.copy())

    t0 = time.perf_counter()
    res = closed_loop(system_name, model_path, "fpga", starts, CLOSED_LOOP_S[system_name], solvers=("ilqr_tf",),
                      backend_options=options, on_run=record)
    if "error" in res:
        return res
    out = {**res["ilqr_tf"], "transport": transport, "wall_s": time.perf_counter() - t0,
           "failed_starts": [r["start"] for r in per_start if not r["success"]],
           "predicted_fraction": counts["predicted"] / max(counts["iterations"], 1)}
    if confirm and transport != "cosim":
        same = []

        def compare(_solver, index, run, _m):
            X, U = kept[index]
            same.append(bool(np.array_equal(X, run.X) and np.array_equal(U, run.U)))

        t1 = time.perf_counter()
        check = closed_loop(system_name, model_path, "fpga", starts[:confirm], CLOSED_LOOP_S[system_name],
                            solvers=("ilqr_tf",), backend_options={**options, "fpga_transport": "cosim"},
                            on_run=compare)
        out["cosim_confirmation"] = ({"error": check["error"]} if "error" in check else
                                     {"starts": len(same), "identical_trajectories": int(sum(same)),
                                      "wall_s": time.perf_counter() - t1})
    return out


def width_search(systems, widths, starts_per_system: int, seed: int, transport: str, confirm: int,
                 progress: Path | None = None, run_key=None) -> dict:
    results = {}
    if progress is not None:
        progress.parent.mkdir(parents=True, exist_ok=True)
    for width in widths:
        results[width] = {}
        for name in systems:
            path = next((p for p in shipped_models(name) if p.name == name), None)
            if path is None:
                continue
            starts = closed_loop_starts(name, seed, starts_per_system)
            stamp = stamp_start(run_key)
            results[width][name] = {**width_set(name, path, width, starts, transport, confirm), **stamp_end(stamp)}
            print(label(width), name, {k: results[width][name].get(k) for k in
                                       ("success", "starts", "wall_s", "cosim_confirmation", "error")},
                  file=sys.stderr, flush=True)
            if progress is not None:
                progress.write_text(json.dumps({label(w): r for w, r in results.items()}, indent=1, default=float))
    if progress is not None and progress.exists():
        progress.unlink()  # complete: everything is in the suite's JSON
    return summarize({"transport": transport, "seed": seed, "starts_per_system": starts_per_system or "full sets",
                      "per_width": {label(w): r for w, r in results.items()}})


def summarize(search: dict) -> dict:
    """Add the two answers (smallest passing width, smallest keeping quality) to a width search; the
    widths in ascending order."""
    results = {parse_widths([k[len("ap_fixed<"):-1]])[0]: v for k, v in search["per_width"].items()}
    best, kept = smallest_passing(results), smallest_keeping_quality(results)
    return {**search, "per_width": {label(w): results[w] for w in sorted(results)},
            "smallest_passing": label(best) if best else None,
            "smallest_keeping_quality": label(kept) if kept else None}


EARLIER_PER_MODEL = "earlier per-model"


def merge_saved(out: list, search: dict | None, runs: dict, saved_path: Path, systems) -> tuple:
    """Keep the saved rows this run did not redo: the per-model results of the other systems, and the
    width-search sets of other (width, system) pairs when the saved search used the same start sets.
    Returns (results, search, runs), ``runs`` holding the saved runs that rows still name."""
    try:
        saved = json.loads(saved_path.read_text())
    except (OSError, ValueError):
        return out, search, runs
    kept = [r for r in saved.get("results", []) if r["system"] not in systems]
    old = saved.get("width_search")
    # Older files kept the runs inside the width search, and per-model rows named none: they get the
    # file's own last command and machine, which is all that is known of them.
    runs = {**((old or {}).get("runs") or {}), **(saved.get("runs") or {}), **runs}
    unnamed = [r for r in kept if "run" not in r]
    if unnamed and saved.get("command"):
        runs.setdefault(EARLIER_PER_MODEL, f"per-model rows from before each row named its run; the file holding "
                                           f"them was last written by `{saved['command']}`. "
                                           + (machine_line(saved["machine"]) if saved.get("machine") else ""))
        kept = [r if "run" in r else {**r, "run": EARLIER_PER_MODEL} for r in kept]
    out = kept + out
    if search is None:  # --skip-closed-loop: the saved search stays, each row with its own run
        search = old
    elif old and all(old.get(k) == search[k] for k in ("transport", "seed", "starts_per_system")):
        per_width = {k: dict(v) for k, v in old["per_width"].items()}
        for k, v in search["per_width"].items():
            per_width.setdefault(k, {}).update(v)
        search = summarize({**search, "per_width": per_width})
    if search is not None:
        search = {k: v for k, v in search.items() if k != "runs"}
    named = {r.get("run") for r in out} | {v.get("run") for per_system in (search or {}).get("per_width", {}).values()
                                          for v in per_system.values()}
    return out, search, {k: v for k, v in runs.items() if k in named}


# Thread counts of the numeric libraries: they change wall times (not results), so a run names them.
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def run_key(run: dict, systems) -> str:
    """The name rows give their run: code version, UTC start and the systems. The systems keep apart the
    runs of one suite split by ``--systems`` (as two processes, one per system): started in the same
    second, with the code and time alone the later merge would keep only one of the two run records."""
    return f"{run['code']} {run['utc_start']} {'+'.join(systems)}"


def run_suite(args) -> dict:
    from quattro_ros.network.checkpoint import code_version

    widths = parse_widths(args.widths) if args.widths else DEFAULT_WIDTHS
    run = {"code": code_version(), "command": "quattro bench " + " ".join(sys.argv[2:]), **machine(),
           "thread_env": {k: os.environ[k] for k in THREAD_ENV if k in os.environ},
           "utc_start": utc_now(), "load_start": load_average()}
    key = run_key(run, args.systems)
    out = []
    for name in args.systems:
        for path in shipped_models(name):
            stamp = stamp_start(key)
            r = run_fpga_bench(path, widths=tuple(sorted(set(widths) | set(DEFAULT_WIDTHS))))
            r.update(stamp_end(stamp), system=name, model_name=path.name)
            out.append(r)
            print(name, path.name, r["cosim"]["median_ms_per_call"], file=sys.stderr)
    search = None
    if not args.skip_closed_loop:
        search = width_search(args.systems, widths, args.starts, args.seed, args.fpga_transport,
                              args.confirm_starts, Path(args.out_dir) / "fpga_width_progress.json", key)
    run.update(utc_end=utc_now(), load_end=load_average())
    out, search, runs = merge_saved(out, search, {key: run}, Path(args.out_dir) / "fpga.json", args.systems)
    return {"results": out, "width_search": search, "runs": runs, "markdown": markdown(out, search, runs)}


def run_cell(runs: dict, row: dict) -> str:
    """The run column of a row: the code version, the row's UTC start-end and its load at both."""
    key = row.get("run")
    run = runs.get(key)
    if not isinstance(run, dict) or "utc_start" not in row:
        return key or "-"  # a run described in words, or a row from before runs were named
    day, t0 = row["utc_start"][:10], row["utc_start"][11:16]
    t1 = row["utc_end"][11:16] if row["utc_end"][:10] == day else row["utc_end"][:16]
    return f"{run['code']}, {day} {t0}-{t1} UTC, load {row['load_start']} / {row['load_end']}"


def run_line(key: str, run) -> str:
    if not isinstance(run, dict):
        return f"Run {key}: {run}"
    env = " ".join(f"{k}={v}" for k, v in (run.get("thread_env") or {}).items())
    note = f" {run['note']}" if run.get("note") else ""  # e.g. a run stopped before its last set
    return (f"Run `{key}`: `{(env + ' ') if env else ''}{run['command']}`, {run['utc_start']} to {run['utc_end']} UTC."
            f"{note} " + machine_line(run))


def markdown(out: list, search: dict | None, runs: dict | None = None) -> str:
    """The BENCHMARKS.md section from the suite's results (also from a saved bench_results/fpga.json)."""
    runs = runs or {}
    md = ["## FPGA kernel (no board: C simulation, emulation and estimates)\n",
          "`quattro bench fpga`. The C simulation is the HLS C++ compiled with g++ -O3 and run on this CPU: "
          "its wall time is a SIMULATION, not FPGA latency. Cycle counts are an ESTIMATE from loop trip counts "
          "and pragmas read from the kernel sources (quattro_ros/inference/fpga/cycles.py), not synthesis "
          "results. The emulation "
          "(`fpga_transport=emulate`, quattro_ros/inference/fpga/emulation.py) recomputes the ap_fixed C "
          "simulation's arithmetic in numpy/numba; the column 'emulation = C-sim' says whether its outputs "
          "were bit-identical to the C simulation's on the inputs of that row.\n"]
    cfgs = {"ap_fixed<{width},{int_bits}>, {par}x{par_out}".format(**r["cycle_estimate"]["config"]) for r in out}
    md.append(f"The cycle and resource columns are for the latency-oriented build ({', '.join(sorted(cfgs))} "
              f"MACs per cycle in the linear layers) on {out[0]['cycle_estimate']['resources']['part']}; "
              "`python hls/cycle_model.py` has the other builds.\n")
    md.append(table(["model", "float cosim ms/call (simulation)", "torch decode ms (same CPU)",
                     "float max error vs torch", "cycles (ESTIMATE)", "ms at 80 / 200 MHz (ESTIMATE)",
                     "DSP / BRAM36 (ESTIMATE)", "fits", "paper FPGA ms", "run"],
                    [(r["model_name"], f"{r['cosim']['median_ms_per_call']:.2f}",
                      f"{r['cosim']['torch_decode_median_ms_1thread']:.2f}", f"{r['cosim']['float_max_abs_error']:.1e}",
                      f"{r['cycle_estimate']['total_cycles']:,}",
                      " / ".join(f"{v:.2f}" for v in r["cycle_estimate"]["latency_ms"].values()),
                      f"{r['cycle_estimate']['resources']['dsp']:,} / {r['cycle_estimate']['resources']['bram36']:,}",
                      "yes" if r["cycle_estimate"]["resources"]["fits"] else "no",
                      r["cycle_estimate"]["paper_fpga_ms"].get(r["system"], "-"), run_cell(runs, r))
                     for r in out]))
    md.append("\n### Fixed point against torch (decoder output, normalized units)\n")
    md.append(table(["model", "width", "decoder MSE", "max error", "gains MSE (normalized)",
                     "fixed C-sim ms/call", "emulation ms/call", "emulation = C-sim (inputs)"],
                    [(r["model_name"], k, f"{v['decoder_mse']:.2e}", f"{v['decoder_max_abs_error']:.2e}",
                      f"{v['gains_mse_normalized']:.2e}", f"{v['cosim_ms_per_call']:.1f}",
                      f"{v['emulation_ms_per_call']:.2f}",
                      f"{'bit-identical' if v['emulation_bit_identical'] else 'DIFFERS'} ({v['n_inputs']})")
                     for r in out for k, v in r["fixed_point"].items()]))
    if search is not None:
        md.append(f"\n### Smallest width: closed loop per width (iLQR-TF, fpga backend, transport "
                  f"`{search['transport']}`)\n")
        md.append(f"Starts: {search['starts_per_system']} (cart-pole 21x21 grid, {CLOSED_LOOP_S['cartpole']:g} s; "
                  f"quadrotor held-out Latin hypercube seed {search['seed']}, {CLOSED_LOOP_S['quadrotor']:g} s; "
                  "success as in `quattro bench tf`). The 'cosim' column re-runs the first starts of each set with "
                  "the `cosim` transport (the C simulation) and counts bit-identical trajectories. "
                  + SAFETY_NET_NOTE + "\n")
        rows = []
        for k, per_system in search["per_width"].items():
            for name, v in sorted(per_system.items()):
                if "error" in v:
                    rows.append((k, name, "error: " + v["error"][:80], "-", "-", "-", "-", "-", "-", "-",
                                 run_cell(runs, v)))
                    continue
                c = v.get("cosim_confirmation", {})
                rows.append((k, name, f"{v['success']} / {v['starts']}", f"{v['iterations_mean']:.2f}",
                             f"{v['predicted_fraction']:.0%}", v["fallbacks"], f"{v['cost_total']:.1f}",
                             f"{v['worst_final_error']:.1e}", f"{v['wall_s']:.0f}",
                             f"{c['identical_trajectories']} / {c['starts']}" if "starts" in c else
                             c.get("error", "-"), run_cell(runs, v)))
        md.append(table(["width", "system", "success / starts", "iters/solve", "predicted iterations",
                         "fallbacks to exact", "closed-loop cost (sum)", "worst final error",
                         "wall s", "cosim: identical / re-run", "run (code, UTC, load 1 min start / end)"], rows))
        md.append(f"\nSmallest width passing every start of both systems: "
                  f"**{search['smallest_passing'] or 'none of the widths run'}** (with the safety net's help). "
                  f"Smallest width that also keeps iLQR-TF's quality (every start passes, closed-loop cost at most "
                  f"{COST_TOL:.0%} and fallbacks at most {FALLBACK_TOL:.0%} above the widest width run): "
                  f"**{search.get('smallest_keeping_quality') or 'none of the widths run'}**.")
        if search.get("machine"):  # a file from before the rows named their runs
            md.append(f"\nClosed-loop width search run: {machine_line(search['machine'])}")
    md += [f"\n{run_line(k, run)}" for k, run in runs.items()]
    return "\n".join(md)
