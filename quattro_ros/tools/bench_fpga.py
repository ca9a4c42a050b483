"""``quattro bench fpga``: the FPGA kernel without a board.

Per shipped model: C-simulation wall time per call (a SIMULATION on this CPU),
the fixed-point error of each width against torch, the cycle ESTIMATE of
hls/cycle_model.py at 80 and 200 MHz beside the paper's latencies, and a
closed-loop check of each width with the fpga backend (cosim transport) on a
few starts (the fixed-point C simulation costs 0.3-1 s per call, so the full
start sets are out of reach here).
"""
from __future__ import annotations

import sys

import numpy as np

from ..inference.fpga_bench import DEFAULT_WIDTHS, run_fpga_bench
from ..systems import get_system
from .bench_tf import shipped_models
from .benchmarks_md import table

CHECK_STARTS = {"cartpole": ([0.3, 0.0, 0.4, 0.0], 2.0),
                "quadrotor": ([0.1, -0.1, 0.4, 0, 0, 0, 0.1, -0.05, 0.2, 0, 0, 0], 1.0)}


def closed_loop_width(system_name: str, model_path, width) -> dict:
    from sim_bridge.closed_loop import run_closed_loop
    from ..control.policies import MPCPolicy
    from .factory import make_mpc
    system = get_system(system_name)
    options = {"fpga_transport": "cosim"}
    if width is not None:
        options.update(number_type="fixed", fixed_width=width[0], fixed_int_bits=width[1])
    mpc, notes = make_mpc(system, "ilqr_tf", backend="fpga", model_path=model_path, backend_options=options)
    if notes:
        return {"error": notes[0]}
    x0, duration = CHECK_STARTS[system_name]
    run = run_closed_loop(system, MPCPolicy(mpc), np.array(x0), duration)
    m = run.evaluate(system_name)
    its = sum(i["iterations"] for i in run.infos)
    return {"final_state_error": m["final_state_error"], "duration_s": duration,
            "predicted_fraction": sum(i["predicted_iterations"] for i in run.infos) / max(its, 1),
            "fallbacks": int(sum(i["fallbacks"] for i in run.infos))}


def run_suite(args) -> dict:
    out = []
    for name in args.systems:
        for path in shipped_models(name):
            r = run_fpga_bench(path, widths=DEFAULT_WIDTHS)
            r["system"], r["model_name"] = name, path.name
            if not args.skip_closed_loop and path.name == name:  # the paper-size model only: fixed-point C-sim is slow
                r["closed_loop"] = {label: closed_loop_width(name, path, w) for label, w in
                                    [("float", None)] + [(f"ap_fixed<{w},{i}>", (w, i)) for w, i in DEFAULT_WIDTHS]}
            out.append(r)
            print(name, path.name, r["cosim"]["median_ms_per_call"], file=sys.stderr)
    md = ["## FPGA kernel (no board: C simulation and estimates)\n",
          "`quattro bench fpga`. The C simulation is the HLS C++ compiled with g++ and run on this CPU: its "
          "wall time is a SIMULATION, not FPGA latency. Cycle counts are an ESTIMATE from loop trip counts and "
          "pragmas (hls/cycle_model.py), not synthesis results.\n"]
    md.append(table(["model", "float cosim ms/call (simulation)", "torch decode ms (same CPU)",
                     "float max error vs torch", "cycles (ESTIMATE)", "ms at 80 / 200 MHz (ESTIMATE)",
                     "paper FPGA ms"],
                    [(r["model_name"], f"{r['cosim']['median_ms_per_call']:.2f}",
                      f"{r['cosim']['torch_decode_median_ms_1thread']:.2f}", f"{r['cosim']['float_max_abs_error']:.1e}",
                      f"{r['cycle_estimate']['total_cycles']:,}",
                      " / ".join(f"{v:.2f}" for v in r["cycle_estimate"]["latency_ms"].values()),
                      r["cycle_estimate"]["paper_fpga_ms"].get(r["system"], "-")) for r in out]))
    md.append("\n### Fixed point against torch (decoder output, normalized units)\n")
    md.append(table(["model", "width", "decoder MSE", "max error", "gains MSE (normalized)"],
                    [(r["model_name"], k, f"{v['decoder_mse']:.2e}", f"{v['decoder_max_abs_error']:.2e}",
                      f"{v['gains_mse_normalized']:.2e}") for r in out for k, v in r["fixed_point"].items()]))
    if not args.skip_closed_loop:
        md.append("\n### Closed loop with the fpga backend (cosim), one start per system\n")
        md.append(table(["model", "number type", "final state error", "seconds", "predicted iterations",
                         "fallbacks"],
                        [(r["model_name"], k, f"{v.get('final_state_error', float('nan')):.2e}",
                          v.get("duration_s", "-"), f"{v.get('predicted_fraction', 0):.0%}", v.get("fallbacks", "-"))
                         for r in out for k, v in r.get("closed_loop", {}).items()]))
    return {"results": out, "markdown": "\n".join(md)}
