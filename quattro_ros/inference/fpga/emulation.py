"""A bit-exact numpy/numba emulation of the ap_fixed C simulation of hls/.

Why: the fixed-point C simulation (the kernel's own C++ with hls4ml's
``ap_fixed``) costs ~20-110 ms per decode call on this CPU even after the
C-sim fast path of ``hls/include/qk_csim_fast.h``; the full closed-loop start
sets need ~10^5 calls per width. This module computes the *same bits* in a
few ms, and is checked against the C simulation on recorded inputs
(test/fpga/test_emulation.py; ``quattro bench fpga`` re-checks it on every run
and confirms a subset of closed-loop starts with the cosim transport).
Everything it produces is labelled "emulation".

What it reproduces, operation by operation (hls/include/*.h):

- data_t = ap_fixed<W, I, AP_RND_CONV, AP_SAT>, held as its raw integer
  (value * 2^F, F = W - I). float -> data_t: round half to even of the exact
  value * 2^F, then saturate (``layout.to_fixed``, the same rule).
- linear: y = data_t(b + sum_k x_k w_k) with accum_t = ap_fixed<2W+8, 2I+8>
  (wraps modulo 2^(2W+8), exact products). The integer sums are done by a
  float64 BLAS matmul when a bound shows every partial sum is an integer
  below 2^53 (then any summation order gives the exact sum), otherwise by
  int64 arithmetic (exact modulo 2^64, which is all that a 2W+8 <= 64-bit
  accumulator keeps), otherwise by Python integers. The accumulator is
  wrapped to 2W+8 bits, ReLU'd, rounded half to even by F bits and saturated.
- attention and layer norm: the float (``nl_t``) parts in the C loops' order,
  in float32 (numba, no fastmath: IEEE single operations, no reassociation or
  contraction), exp by the same ``expf`` of the C library that the C
  simulation calls. ap_fixed -> float is round-to-nearest-even of the exact
  value (ap_fixed's ``to_float``), i.e. int64 -> float32 conversion then an
  exact scaling by 2^-F.

Limits (an ``FpgaError``, never a silent difference): W <= 32; non-finite
values (a float NaN/Inf becoming data_t) are not modelled.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from quattro_ros.inference.fpga.layout import LN_EPS, FpgaError, KernelDims, from_fixed, to_fixed, unflatten_weights

# Integers below 2^53 are exact in float64; one bit of margin for the rounding of the bound itself.
_EXACT_F64 = 2.0 ** 52

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _rne_sat(t, lo, hi):
    """Round half to even of an exactly representable float64 t, then clamp to [lo, hi]."""
    r = math.floor(t)
    d = t - r
    if d > 0.5 or (d == 0.5 and (r * 0.5) != math.floor(r * 0.5)):
        r += 1.0
    if r < lo:
        return lo
    if r > hi:
        return hi
    return r


@_jit
def _expf(x):
    """exp of a float32 as the C simulation's std::exp(float): the C library's expf (no SVML here)."""
    return np.float32(math.exp(x))


@_jit
def _attention(qkv, out, n_head, head_dim, frac, lo, hi, acc_bits, scale):
    """qk_attention.h on raw data_t integers held in float64 (qkv [L, 3d] -> out [L, d])."""
    L = qkv.shape[0]
    d = n_head * head_dim
    to_f = np.float32(2.0 ** -frac)
    to_f2 = np.float32(2.0 ** (-2 * frac))
    to_raw = 2.0 ** frac
    wrap = acc_bits < 64
    mod = np.int64(1) << (acc_bits if wrap else 0)
    half = np.int64(1) << ((acc_bits - 1) if wrap else 0)
    qi = np.empty((L, 2 * d), dtype=np.int64)
    for t in range(L):
        for c in range(2 * d):
            qi[t, c] = np.int64(qkv[t, c])
    prob = np.empty((L, L), dtype=np.float32)
    acc = np.empty((L, head_dim), dtype=np.float32)
    total = np.empty(L, dtype=np.float32)
    for h in range(n_head):
        qo = h * head_dim
        ko = d + h * head_dim
        vo = 2 * d + h * head_dim
        for i in range(L):
            m = np.float32(-np.inf)
            for j in range(i + 1):
                dot = np.int64(0)
                for c in range(head_dim):
                    dot += qi[i, qo + c] * qi[j, ko + c]
                if wrap:
                    dot = ((dot + half) & (mod - 1)) - half
                s = (np.float32(dot) * to_f2) * scale
                prob[i, j] = s
                if s > m:
                    m = s
            for j in range(i + 1):
                prob[i, j] = _expf(prob[i, j] - m)
            total[i] = np.float32(0)
            for c in range(head_dim):
                acc[i, c] = np.float32(0)
        for j in range(L):
            for i in range(j, L):
                e = prob[i, j]
                total[i] += e
                for c in range(head_dim):
                    acc[i, c] += e * (np.float32(qkv[j, vo + c]) * to_f)
        for i in range(L):
            inv = np.float32(1) / total[i]
            for c in range(head_dim):
                out[i, qo + c] = _rne_sat(np.float64(acc[i, c] * inv) * to_raw, lo, hi)


@_jit
def _add_layernorm(x, b, gamma, beta, frac, lo, hi, eps):
    """qk_layernorm.h in place on raw integers held in float64: x = LN(x + b) * gamma + beta."""
    L, d = x.shape
    to_f = np.float32(2.0 ** -frac)
    to_raw = 2.0 ** frac
    fd = np.float32(d)
    row = np.empty(d, dtype=np.float32)
    for t in range(L):
        s = np.float32(0)
        for c in range(d):
            row[c] = (np.float32(x[t, c]) * to_f) + (np.float32(b[t, c]) * to_f)
            s += row[c]
        mean = s / fd
        sq = np.float32(0)
        for c in range(d):
            dev = row[c] - mean
            sq += dev * dev
        rstd = np.float32(1) / np.float32(math.sqrt(sq / fd + eps))
        for c in range(d):
            g = np.float32(gamma[c]) * to_f
            be = np.float32(beta[c]) * to_f
            v = ((row[c] - mean) * rstd) * g + be
            x[t, c] = _rne_sat(np.float64(v) * to_raw, lo, hi)


class FixedPointEmulator:
    """decode(h) of the ap_fixed<W, I> kernel, bit for bit, without the C simulation."""

    def __init__(self, dims: KernelDims, width: int, int_bits: int):
        if not (0 < int_bits < width <= 32):
            raise FpgaError(f"the fixed-point emulation covers 0 < I < W <= 32, got W={width} I={int_bits}")
        self.dims, self.width, self.int_bits = dims, int(width), int(int_bits)
        self.frac = self.width - self.int_bits
        self.acc_bits = 2 * self.width + 8
        self.lo, self.hi = float(-(2 ** (self.width - 1))), float(2 ** (self.width - 1) - 1)
        self.scale = np.float32(1) / np.sqrt(np.float32(dims.head_dim))
        self.eps = np.float32(LN_EPS)  # QK_LN_EPS of the generated config
        self.layers = None
        self.paths = {"float64": 0, "int64": 0, "python_int": 0}

    # -- weights
    def load_weights(self, flat: np.ndarray) -> None:
        layers = []
        for layer in unflatten_weights(np.asarray(flat, dtype=np.float32), self.dims):
            q = {k: self._raw(v) for k, v in layer.items()}
            for k in ("self_attn.in_proj_weight", "self_attn.out_proj.weight", "linear1.weight", "linear2.weight"):
                q[k + ":l1max"] = float(np.abs(q[k]).sum(axis=1).max())
                q[k + ":T"] = np.ascontiguousarray(q[k].T)
            layers.append(q)
        self.layers = layers

    def _raw(self, values) -> np.ndarray:
        """float -> data_t raw integers (exact in float64)."""
        return to_fixed(values, self.width, self.int_bits).astype(np.float64)

    # -- the layers
    def linear(self, x: np.ndarray, layer: dict, name: str, bias: np.ndarray, relu: bool) -> np.ndarray:
        w, wt = layer[name], layer[name + ":T"]
        b_acc = bias * 2.0 ** self.frac                # accum_t(b): exact, F more fractional bits
        bound = float(np.abs(x).max()) * layer[name + ":l1max"] + float(np.abs(b_acc).max())
        if bound < _EXACT_F64:
            self.paths["float64"] += 1
            acc = x @ wt + b_acc                       # every partial sum an integer < 2^53: exact
            if bound >= 2.0 ** (self.acc_bits - 1):    # the accumulator could have wrapped
                acc = self._wrap(acc.astype(np.int64)).astype(np.float64)
            if relu:
                acc = np.maximum(acc, 0.0)
            return np.clip(np.rint(acc * 2.0 ** -self.frac), self.lo, self.hi)
        if self.acc_bits <= 64 or bound < 2.0 ** 63:
            self.paths["int64"] += 1                   # exact modulo 2^64, enough for <= 64 accumulator bits
            acc = x.astype(np.int64) @ w.astype(np.int64).T + b_acc.astype(np.int64)
        else:
            self.paths["python_int"] += 1
            acc = x.astype(np.int64).astype(object) @ w.astype(np.int64).astype(object).T + \
                b_acc.astype(np.int64).astype(object)
        acc = self._wrap(acc)
        if relu:
            acc = np.where(acc < 0, 0, acc)
        return self._round_int(acc)

    def _wrap(self, acc):
        """Keep the low 2W+8 bits, signed (accum_t's AP_WRAP)."""
        if self.acc_bits >= 64 and acc.dtype != object:
            return acc
        bits = self.acc_bits
        if acc.dtype == object:
            m, h = 1 << bits, 1 << (bits - 1)
            return np.array([((int(v) + h) % m) - h for v in acc.ravel()], dtype=object).reshape(acc.shape)
        m, h = np.int64(1) << np.int64(bits), np.int64(1) << np.int64(bits - 1)
        return ((acc + h) & (m - 1)) - h

    def _round_int(self, acc) -> np.ndarray:
        """accum_t -> data_t on integers: round half to even by F bits, saturate."""
        f = self.frac
        if acc.dtype == object:
            flat = []
            for v in acc.ravel():
                q, r = divmod(int(v), 1 << f)
                half = 1 << (f - 1)
                q += 1 if (r > half or (r == half and q & 1)) else 0
                flat.append(min(max(q, int(self.lo)), int(self.hi)))
            return np.array(flat, dtype=np.float64).reshape(acc.shape)
        q = acc >> f
        r = acc - (q << f)
        half = np.int64(1) << np.int64(f - 1)
        q = q + ((r > half) | ((r == half) & ((q & 1) == 1)))
        return np.clip(q, int(self.lo), int(self.hi)).astype(np.float64)

    def decode_one(self, h: np.ndarray) -> np.ndarray:
        dims = self.dims
        x = self._raw(h)                                # the bridge: io_t(float)
        for p in self.layers:
            qkv = self.linear(x, p, "self_attn.in_proj_weight", p["self_attn.in_proj_bias"], False)
            if float(np.abs(qkv).max()) ** 2 * dims.head_dim >= 2.0 ** 63:
                raise FpgaError("fixed-point emulation: q.k could leave int64; use the cosim transport")
            heads = np.empty((dims.seq_len, dims.d_model))
            _attention(qkv, heads, dims.n_head, dims.head_dim, self.frac, self.lo, self.hi,
                       self.acc_bits, self.scale)
            branch = self.linear(heads, p, "self_attn.out_proj.weight", p["self_attn.out_proj.bias"], False)
            _add_layernorm(x, branch, p["norm1.weight"], p["norm1.bias"], self.frac, self.lo, self.hi, self.eps)
            hidden = self.linear(x, p, "linear1.weight", p["linear1.bias"], True)
            branch = self.linear(hidden, p, "linear2.weight", p["linear2.bias"], False)
            _add_layernorm(x, branch, p["norm2.weight"], p["norm2.bias"], self.frac, self.lo, self.hi, self.eps)
        return from_fixed(x, self.width, self.int_bits).astype(np.float32)  # the bridge: float(io_t)

    def decode(self, h: np.ndarray) -> np.ndarray:
        if self.layers is None:
            raise FpgaError("decode() before load_weights()")
        h = np.asarray(h, dtype=np.float32)
        if not np.isfinite(h).all():
            raise FpgaError("fixed-point emulation: non-finite decoder input (not modelled)")
        return np.stack([self.decode_one(h[b]) for b in range(h.shape[0])])
