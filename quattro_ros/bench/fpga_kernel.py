"""Measurements of the FPGA kernel that need no board (for ``quattro bench``).

- cosim wall time per decode call: the HLS C++ compiled natively with g++.
  This is a SIMULATION of the kernel's arithmetic on the host CPU; it says
  nothing about the FPGA's latency.
- fixed-point error: MSE and max |error| of ap_fixed<W,I> builds against
  PyTorch's float32 ``decode`` on the same inputs (decoder output, i.e. the
  normalized hidden states the head reads), and of the final gains.
- the cycle and resource ESTIMATE (``inference.fpga.cycles``) for the model's shape,
  at the latency-oriented build (the default ap_fixed, ``fpga.params.DEFAULT_FIXED``, 32 x 16 MACs per cycle), at
  80 and 200 MHz, beside the paper's FPGA latencies.
"""
from __future__ import annotations

import sys
import time

import numpy as np

DEFAULT_WIDTHS = ((12, 5), (16, 6), (24, 10), (32, 12))


def _load(model_path):
    if not isinstance(model_path, (str, bytes)) and hasattr(model_path, "layers"):
        return model_path, {}
    from quattro_ros.network.checkpoint import load_checkpoint

    return load_checkpoint(model_path)


def run_fpga_bench(model_path, widths=DEFAULT_WIDTHS, n_timing: int = 20, n_fixed: int = 4, seed: int = 0,
                   par: int = 16, cache_dir=None) -> dict:
    """-> dict with ``cosim`` timing, ``fixed_point`` errors per width and ``cycle_estimate``.

    ``model_path``: a checkpoint, or an in-memory GainTransformer. ``n_fixed``
    inputs are used for the ap_fixed builds (C simulation ~20-110 ms per call)
    and compared bit for bit with the emulation transport, ``n_timing`` for
    the float timing.
    """
    import torch

    from quattro_ros.inference.fpga.backend import FpgaBackend
    from quattro_ros.inference.fpga.layout import dims_from_model
    from quattro_ros.inference.fpga.export import sample_decoder_inputs

    model, card = _load(model_path)
    dims = dims_from_model(model)
    h = sample_decoder_inputs(model, max(n_timing, n_fixed), seed)
    with torch.no_grad():
        ref = model.decode(torch.from_numpy(h)).numpy()
        ref_gains = model.project(torch.from_numpy(ref)).numpy()

    result = {"model": str(model_path) if card else type(model).__name__, "system": card.get("system"),
              "kernel": dims.as_dict(), "par": par}

    t0 = time.perf_counter()
    fb = FpgaBackend(model=model, number_type="float", par=par, cache_dir=cache_dir)
    build_s = time.perf_counter() - t0
    fb.decode(h[:1])  # warm
    times = []
    for i in range(n_timing):
        t = time.perf_counter()
        out = fb.decode(h[i:i + 1])
        times.append(time.perf_counter() - t)
    ms = 1e3 * np.asarray(times)
    float_out = fb.decode(h[:n_fixed])
    # The same decode() in PyTorch on the same CPU, one sequence per call (side by side).
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    ttimes = []
    with torch.inference_mode():
        hb = torch.from_numpy(h)
        model.decode(hb[:1])
        for i in range(n_timing):
            t = time.perf_counter()
            model.decode(hb[i:i + 1])
            ttimes.append(time.perf_counter() - t)
    torch.set_num_threads(threads)
    result["cosim"] = {
        "label": "SIMULATION: HLS C++ compiled with g++ -O3 on this CPU, float build; not FPGA latency",
        "median_ms_per_call": float(np.median(ms)), "p90_ms_per_call": float(np.percentile(ms, 90)),
        "n_calls": n_timing, "build_or_cache_s": round(build_s, 3),
        "torch_decode_median_ms_1thread": float(np.median(1e3 * np.asarray(ttimes))),
        "float_max_abs_error": float(np.abs(float_out - ref[:n_fixed]).max()),
        "library": fb.info()["transport"]["library"],
    }
    fb.close()

    fixed = {}
    for w, i in widths:
        t0 = time.perf_counter()
        be = FpgaBackend(model=model, number_type="fixed", fixed_width=w, fixed_int_bits=i, par=par,
                         cache_dir=cache_dir)
        build_s = time.perf_counter() - t0
        t = time.perf_counter()
        out = be.decode(h[:n_fixed])
        per_call = (time.perf_counter() - t) / n_fixed
        with torch.no_grad():
            gains = model.project(torch.from_numpy(out)).numpy()
        err = out - ref[:n_fixed]
        # The bit-exact emulation (transport 'emulate') on the same inputs: identical bits or not.
        emu = FpgaBackend(model=model, number_type="fixed", fixed_width=w, fixed_int_bits=i, transport="emulate")
        emu.decode(h[:1])  # numba compile / cache load
        t = time.perf_counter()
        emu_out = emu.decode(h[:n_fixed])
        emu_ms = 1e3 * (time.perf_counter() - t) / n_fixed
        fixed[f"ap_fixed<{w},{i}>"] = {
            "decoder_mse": float((err ** 2).mean()), "decoder_max_abs_error": float(np.abs(err).max()),
            "gains_mse_normalized": float(((gains - ref_gains[:n_fixed]) ** 2).mean()),
            "finite": bool(np.isfinite(out).all()), "n_inputs": n_fixed,
            "cosim_ms_per_call": 1e3 * per_call, "build_or_cache_s": round(build_s, 3),
            "emulation_ms_per_call": emu_ms,
            "emulation_bit_identical": bool(np.array_equal(emu_out.view(np.uint32), out.view(np.uint32))),
            "emulation_max_abs_difference": float(np.abs(emu_out - out).max()),
        }
        emu.close()
        be.close()
    result["fixed_point"] = fixed

    from quattro_ros.inference.fpga import cycles as fpga_cycles
    from quattro_ros.inference.fpga.params import DEFAULT_FIXED

    w, i = DEFAULT_FIXED
    cfg = fpga_cycles.Config(fpga_cycles.Shape.of(dims), w, i, *fpga_cycles.LATENCY_BUILD)
    est = fpga_cycles.estimate(dims, cfg=cfg)
    result["cycle_estimate"] = {"label": est["label"], "config": est["config"], "total_cycles": est["total_cycles"],
                                "latency_ms": est["latency_ms"], "per_layer_cycles": est["per_layer_cycles"],
                                "resources": est["resources"],
                                "paper_fpga_ms": {k: v[0] for k, v in fpga_cycles.PAPER_LATENCY_MS.items()}}
    return result


if __name__ == "__main__":  # python -m quattro_ros.bench.fpga_kernel [CHECKPOINT | cartpole | quadrotor]
    import json

    arg = sys.argv[1] if len(sys.argv) > 1 else "cartpole"
    from quattro_ros.systems import SYSTEMS

    if arg in SYSTEMS:
        import torch

        from quattro_ros.network.model import GainTransformer

        torch.manual_seed(0)
        arg = GainTransformer.for_system(arg).eval()
    print(json.dumps(run_fpga_bench(arg), indent=1))
