"""``quattro export-hls``: a checkpoint -> the HLS kernel's weights and config.

Writes into ``--out`` (default ``<checkpoint>/hls``):

    quattro_config.h     the kernel's compile-time shape (-I this folder)
    weights.bin          QKWEIGHT float32 words, the order of layout.LAYER_TENSORS
    weights_fixedW_I.bin the same as ap_fixed<W,I> words (one per --fixed W,I)
    weights.json         name, shape and word offset of every tensor
    test_inputs.bin      --vectors N: decoder inputs (QKTENSOR [N, L, d])
    test_expected.bin    and PyTorch's decode() of them, for hls/tb/qk_tb.cpp

``--check`` reads every written weight file back and compares it with the
checkpoint's tensors (exactly for float32; within half an LSB, or the
saturation limit, for fixed point), and exits 1 if anything differs.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from quattro_ros.inference.fpga.layout import (
    FpgaError,
    KernelDims,
    config_header,
    decoder_layers,
    dims_from_model,
    flatten_weights,
    quantize,
    read_weights,
    unflatten_weights,
    write_manifest,
    write_tensor,
    write_weights,
)


def check_round_trip(model, files: list[Path]) -> list[str]:
    """Problems found reading ``files`` back against ``model``'s tensors (empty = all good)."""
    problems = []
    dims = dims_from_model(model)
    for path in files:
        flat, got_dims, fixed = read_weights(path)
        if got_dims != dims:
            problems.append(f"{path.name}: dims {'; '.join(dims.differences(got_dims))}")
            continue
        for layer, (module, tensors) in enumerate(zip(decoder_layers(model), unflatten_weights(flat, dims))):
            state = module.state_dict()
            for name, value in tensors.items():
                want = state[name].detach().cpu().float().numpy()
                if fixed is not None:
                    want = quantize(want, *fixed)
                if value.shape != want.shape or not np.array_equal(value, want):
                    err = float(np.abs(value - want).max()) if value.shape == want.shape else float("nan")
                    problems.append(f"{path.name}: layers.{layer}.{name} differs (max |diff| {err:.3g})")
    return problems


def export(model, out: Path, fixed: list[tuple[int, int]] = (), vectors: int = 0, seed: int = 0,
           source: str = "") -> dict:
    """Write the kernel files for ``model`` into ``out``; returns {kind: path}."""
    import torch

    out.mkdir(parents=True, exist_ok=True)
    dims = dims_from_model(model)
    flat = flatten_weights(model, dims)
    written = {"config": out / "quattro_config.h"}
    written["config"].write_text(config_header(dims, source))
    written["weights"] = write_weights(out / "weights.bin", flat, dims)
    for w, i in fixed:
        written[f"weights_fixed{w}_{i}"] = write_weights(out / f"weights_fixed{w}_{i}.bin", flat, dims, (w, i))
    written["manifest"] = write_manifest(out / "weights.json", dims, {"source": source})
    if vectors > 0:
        h = sample_decoder_inputs(model, vectors, seed)
        with torch.no_grad():
            expected = model.decode(torch.from_numpy(h)).numpy()
        written["test_inputs"] = write_tensor(out / "test_inputs.bin", h)
        written["test_expected"] = write_tensor(out / "test_expected.bin", expected)
        for w, i in fixed:
            if w <= 32:  # the emulation's range
                path = out / f"tolerance_fixed{w}_{i}.txt"
                path.write_text(f"{fixed_tolerance(model, dims, flat, h, expected, w, i):.3e}\n")
                written[f"tolerance_fixed{w}_{i}"] = path
    return written


TOLERANCE_MARGIN = 1.25


def fixed_tolerance(model, dims, flat, h, expected, width: int, int_bits: int) -> float:
    """Testbench tolerance of an ap_fixed<width, int_bits> build on these vectors: the largest error of
    the bit-exact emulation (the C simulation's own bits) against torch, with a 25 % margin. A Vitis
    C simulation that rounds or saturates differently from g++'s shows up as a failure."""
    from quattro_ros.inference.fpga.emulation import FixedPointEmulator

    emu = FixedPointEmulator(dims, width, int_bits)
    emu.load_weights(flat)
    return TOLERANCE_MARGIN * float(np.abs(emu.decode(h) - expected).max())


def sample_decoder_inputs(model, count: int, seed: int = 0) -> np.ndarray:
    """Decoder inputs the way the controller makes them: ``tokens`` of N(0,1) normalized features.

    Falls back to N(0,1) tokens for a bare decoder (no ``tokens`` method).
    """
    import torch

    g = torch.Generator().manual_seed(seed)
    dims = dims_from_model(model)
    with torch.no_grad():
        if hasattr(model, "tokens"):
            x = torch.randn(count, model.horizon + 1, model.n, generator=g)
            p = torch.randn(count, model.prompt_len, model.token_dim, generator=g)
            h = model.tokens(x, p)
        else:
            h = torch.randn(count, dims.seq_len, dims.d_model, generator=g)
    return np.ascontiguousarray(h.numpy(), dtype=np.float32)
