"""The HLS kernel's contract on the Python side: shape, weight layout, files.

The decoder kernel in ``hls/`` is compiled for one shape (:class:`KernelDims`,
written into the generated ``quattro_config.h``) and reads its weights as one
flat buffer: for each layer, PyTorch's ``TransformerEncoderLayer`` tensors in
this order, each row-major in PyTorch's own ``[out, in]`` layout::

    self_attn.in_proj_weight [3d, d]   self_attn.in_proj_bias [3d]
    self_attn.out_proj.weight [d, d]   self_attn.out_proj.bias [d]
    norm1.weight [d]                   norm1.bias [d]
    linear1.weight [ff, d]             linear1.bias [ff]
    linear2.weight [d, ff]             linear2.bias [d]
    norm2.weight [d]                   norm2.bias [d]

Files (little endian):

- weights ``QKWEIGHT``: 8-byte magic, ten u32 (version, dtype, width,
  int_bits, seq_len, d_model, n_head, d_ff, n_layers, reserved), u64 word
  count, then the words. dtype 0 = float32; dtype 1 = ap_fixed<width,
  int_bits> as two's-complement integers (value * 2**(width-int_bits)) in a
  container of 1, 2, 4 or 8 bytes (the smallest that holds ``width`` bits).
- tensors ``QKTENSOR``: 8-byte magic, u32 rank, u32 dims, float32 data
  (test vectors for the C++ testbench).
"""
from __future__ import annotations

import dataclasses
import json
import struct
from pathlib import Path

import numpy as np

from quattro_ros.control.predictor import PredictorError

WEIGHT_MAGIC = b"QKWEIGHT"
TENSOR_MAGIC = b"QKTENSOR"
FORMAT_VERSION = 1
LN_EPS = 1e-5

# (name in TransformerEncoderLayer, shape as a function of d_model, d_ff)
LAYER_TENSORS = (
    ("self_attn.in_proj_weight", lambda d, f: (3 * d, d)),
    ("self_attn.in_proj_bias", lambda d, f: (3 * d,)),
    ("self_attn.out_proj.weight", lambda d, f: (d, d)),
    ("self_attn.out_proj.bias", lambda d, f: (d,)),
    ("norm1.weight", lambda d, f: (d,)),
    ("norm1.bias", lambda d, f: (d,)),
    ("linear1.weight", lambda d, f: (f, d)),
    ("linear1.bias", lambda d, f: (f,)),
    ("linear2.weight", lambda d, f: (d, f)),
    ("linear2.bias", lambda d, f: (d,)),
    ("norm2.weight", lambda d, f: (d,)),
    ("norm2.bias", lambda d, f: (d,)),
)


class FpgaError(PredictorError):
    """The FPGA backend cannot be built, reached or trusted (says what and why)."""


@dataclasses.dataclass(frozen=True)
class KernelDims:
    """The compile-time shape of the decoder kernel."""

    seq_len: int
    d_model: int
    n_head: int
    d_ff: int
    n_layers: int

    @property
    def head_dim(self) -> int:
        return self.d_model // self.n_head

    @property
    def layer_words(self) -> int:
        return sum(int(np.prod(shape(self.d_model, self.d_ff))) for _, shape in LAYER_TENSORS)

    @property
    def weight_words(self) -> int:
        return self.layer_words * self.n_layers

    @property
    def token_words(self) -> int:
        return self.seq_len * self.d_model

    def differences(self, other: "KernelDims") -> list[str]:
        """``["d_ff: 256 here, 512 there", ...]`` for every field that differs."""
        return [
            f"{f.name}: {getattr(self, f.name)} vs {getattr(other, f.name)}"
            for f in dataclasses.fields(self)
            if getattr(self, f.name) != getattr(other, f.name)
        ]

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)

    def describe(self) -> str:
        """``"seq_len 61, d_model 128, n_head 4, d_ff 256, n_layers 3"``."""
        return ", ".join(f"{f.name} {getattr(self, f.name)}" for f in dataclasses.fields(self))


def decoder_layers(model):
    """The ``nn.ModuleList`` of ``TransformerEncoderLayer`` the kernel replaces."""
    layers = getattr(model, "layers", None)
    if layers is None or len(layers) == 0:
        raise FpgaError(f"{type(model).__name__} has no 'layers' (a ModuleList of TransformerEncoderLayer)")
    return layers


def check_layer_semantics(layer) -> None:
    """Refuse layers the kernel does not implement (pre-norm, GELU, odd eps)."""
    import torch.nn.functional as F

    problems = []
    if getattr(layer, "norm_first", False):
        problems.append("norm_first=True (the kernel is post-norm)")
    act = getattr(layer, "activation", F.relu)
    if not (act is F.relu or getattr(act, "__name__", "") == "relu" or type(act).__name__ == "ReLU"):
        problems.append(f"activation {act!r} (the kernel uses ReLU)")
    for norm in (layer.norm1, layer.norm2):
        if abs(norm.eps - LN_EPS) > 1e-12 or norm.weight is None:
            problems.append(f"layer norm eps {norm.eps} / affine {norm.weight is not None} (kernel: 1e-5, affine)")
    if not layer.self_attn.batch_first:
        problems.append("batch_first=False")
    if layer.self_attn.in_proj_weight is None:
        problems.append("separate q/k/v projection weights (kernel expects a packed in_proj_weight)")
    if problems:
        raise FpgaError("the HLS decoder kernel cannot run this layer: " + "; ".join(problems))


def dims_from_model(model, seq_len: int | None = None) -> KernelDims:
    layers = decoder_layers(model)
    first = layers[0]
    for layer in layers:
        check_layer_semantics(layer)
    if seq_len is None:
        seq_len = getattr(model, "seq_len", None)
        if seq_len is None and hasattr(model, "horizon"):
            seq_len = 2 * int(model.horizon) + 1
    if seq_len is None:
        raise FpgaError(f"cannot tell the token count of {type(model).__name__}; pass seq_len")
    return KernelDims(
        seq_len=int(seq_len),
        d_model=int(first.self_attn.embed_dim),
        n_head=int(first.self_attn.num_heads),
        d_ff=int(first.linear1.out_features),
        n_layers=len(layers),
    )


def flatten_weights(model, dims: KernelDims | None = None) -> np.ndarray:
    """All decoder weights in the kernel's order -> float32 [weight_words]."""
    layers = decoder_layers(model)
    parts = []
    for layer in layers:
        state = layer.state_dict()
        for name, shape in LAYER_TENSORS:
            t = state[name].detach().cpu().float().numpy()
            if dims is not None and t.shape != shape(dims.d_model, dims.d_ff):
                raise FpgaError(f"{name} has shape {t.shape}, expected {shape(dims.d_model, dims.d_ff)}")
            parts.append(t.reshape(-1))
    return np.ascontiguousarray(np.concatenate(parts), dtype=np.float32)


def unflatten_weights(flat: np.ndarray, dims: KernelDims) -> list[dict[str, np.ndarray]]:
    """Inverse of :func:`flatten_weights`: one ``{name: array}`` per layer."""
    flat = np.asarray(flat)
    if flat.size != dims.weight_words:
        raise FpgaError(f"weight buffer has {flat.size} words, {dims} needs {dims.weight_words}")
    out, at = [], 0
    for _ in range(dims.n_layers):
        layer = {}
        for name, shape in LAYER_TENSORS:
            s = shape(dims.d_model, dims.d_ff)
            n = int(np.prod(s))
            layer[name] = flat[at:at + n].reshape(s)
            at += n
        out.append(layer)
    return out


def weight_manifest(dims: KernelDims) -> list[dict]:
    """Name, shape and word offset of every tensor in the flat buffer."""
    rows, at = [], 0
    for layer in range(dims.n_layers):
        for name, shape in LAYER_TENSORS:
            s = shape(dims.d_model, dims.d_ff)
            n = int(np.prod(s))
            rows.append({"name": f"layers.{layer}.{name}", "shape": list(s), "offset": at, "words": n})
            at += n
    return rows


# --- number formats ---------------------------------------------------------

def fixed_container(width: int) -> np.dtype:
    for nbytes, dt in ((1, np.int8), (2, np.int16), (4, np.int32), (8, np.int64)):
        if width <= 8 * nbytes:
            return np.dtype(dt).newbyteorder("<")
    raise FpgaError(f"ap_fixed width {width} is wider than 64 bits")


def to_fixed(values: np.ndarray, width: int, int_bits: int) -> np.ndarray:
    """float -> ap_fixed<width,int_bits,AP_RND_CONV,AP_SAT> raw integers.

    Round half to even (numpy's rint) and saturate, as the kernel's data_t.
    """
    frac = width - int_bits
    lo, hi = -(2 ** (width - 1)), 2 ** (width - 1) - 1
    q = np.rint(np.asarray(values, dtype=np.float64) * 2.0 ** frac)
    return np.clip(q, lo, hi).astype(fixed_container(width))


def from_fixed(words: np.ndarray, width: int, int_bits: int) -> np.ndarray:
    return np.asarray(words, dtype=np.float64) * 2.0 ** -(width - int_bits)


def quantize(values: np.ndarray, width: int, int_bits: int) -> np.ndarray:
    """The float value the kernel's data_t holds for each input."""
    return from_fixed(to_fixed(values, width, int_bits), width, int_bits).astype(np.float32)


# --- files ------------------------------------------------------------------

_HEADER = struct.Struct("<8s10IQ")


def write_weights(path, flat: np.ndarray, dims: KernelDims, fixed: tuple[int, int] | None = None) -> Path:
    """Write the flat buffer as float32, or as ap_fixed words when ``fixed=(W, I)``."""
    path = Path(path)
    flat = np.asarray(flat, dtype=np.float32)
    if flat.size != dims.weight_words:
        raise FpgaError(f"weight buffer has {flat.size} words, {dims} needs {dims.weight_words}")
    if fixed is None:
        dtype, width, ibits, payload = 0, 32, 0, flat.astype("<f4")
    else:
        width, ibits = fixed
        dtype, payload = 1, to_fixed(flat, width, ibits)
    header = _HEADER.pack(WEIGHT_MAGIC, FORMAT_VERSION, dtype, width, ibits, dims.seq_len, dims.d_model,
                          dims.n_head, dims.d_ff, dims.n_layers, 0, flat.size)
    path.write_bytes(header + payload.tobytes())
    return path


def read_weights(path) -> tuple[np.ndarray, KernelDims, tuple[int, int] | None]:
    """-> (float32 words, dims, None or (W, I)). Fixed words come back as their float values."""
    raw = Path(path).read_bytes()
    if len(raw) < _HEADER.size:
        raise FpgaError(f"{path}: too short for a QKWEIGHT header")
    magic, version, dtype, width, ibits, L, d, h, f, nl, _, words = _HEADER.unpack_from(raw)
    if magic != WEIGHT_MAGIC or version != FORMAT_VERSION:
        raise FpgaError(f"{path}: not a QKWEIGHT v{FORMAT_VERSION} file (magic {magic!r}, version {version})")
    dims = KernelDims(L, d, h, f, nl)
    body = raw[_HEADER.size:]
    if dtype == 0:
        flat = np.frombuffer(body, dtype="<f4", count=words).astype(np.float32)
        fixed = None
    elif dtype == 1:
        flat = from_fixed(np.frombuffer(body, dtype=fixed_container(width), count=words), width, ibits)
        flat, fixed = flat.astype(np.float32), (width, ibits)
    else:
        raise FpgaError(f"{path}: unknown dtype code {dtype}")
    return flat, dims, fixed


def write_tensor(path, array: np.ndarray) -> Path:
    a = np.ascontiguousarray(array, dtype="<f4")
    Path(path).write_bytes(TENSOR_MAGIC + struct.pack(f"<I{a.ndim}I", a.ndim, *a.shape) + a.tobytes())
    return Path(path)


def read_tensor(path) -> np.ndarray:
    raw = Path(path).read_bytes()
    if raw[:8] != TENSOR_MAGIC:
        raise FpgaError(f"{path}: not a QKTENSOR file")
    (rank,) = struct.unpack_from("<I", raw, 8)
    dims = struct.unpack_from(f"<{rank}I", raw, 12)
    return np.frombuffer(raw, dtype="<f4", offset=12 + 4 * rank).reshape(dims).copy()


def config_header(dims: KernelDims, source: str = "") -> str:
    """Text of ``quattro_config.h`` for these dimensions."""
    note = f" from {source}" if source else ""
    return f"""// Generated by `quattro export-hls`{note}. Do not edit: re-export instead.
// The compile-time shape of the Quattro decoder kernel (hls/include/qk_decoder.h).
#ifndef QUATTRO_CONFIG_H
#define QUATTRO_CONFIG_H

#define QK_SEQ_LEN {dims.seq_len}   // tokens per sequence (2T+1)
#define QK_D_MODEL {dims.d_model}
#define QK_N_HEAD {dims.n_head}
#define QK_D_FF {dims.d_ff}
#define QK_N_LAYERS {dims.n_layers}
#define QK_LN_EPS 1e-5f
#define QK_WEIGHT_WORDS {dims.weight_words}  // words in the flat weight buffer
#define QK_TOKEN_WORDS {dims.token_words}  // words of one sequence (seq_len * d_model)

#endif  // QUATTRO_CONFIG_H
"""


def dims_from_header(text: str) -> KernelDims:
    """Parse the shape back out of a generated ``quattro_config.h``."""
    import re

    def value(name):
        m = re.search(rf"#define\s+{name}\s+(\d+)", text)
        if not m:
            raise FpgaError(f"config header has no {name}")
        return int(m.group(1))

    return KernelDims(value("QK_SEQ_LEN"), value("QK_D_MODEL"), value("QK_N_HEAD"), value("QK_D_FF"),
                      value("QK_N_LAYERS"))


def write_manifest(path, dims: KernelDims, extra: dict | None = None) -> Path:
    doc = {"format_version": FORMAT_VERSION, "dims": dims.as_dict(), "weight_words": dims.weight_words,
           "tensors": weight_manifest(dims)}
    doc.update(extra or {})
    Path(path).write_text(json.dumps(doc, indent=1))
    return Path(path)
