"""Cycle ESTIMATE of the Quattro decoder kernel, from its loops and pragmas.

This is a paper model, not a synthesis report: it walks the loop nests of
hls/include/*.h and hls/src/qk_decoder.cpp, multiplies trip counts by the
initiation interval (II) the pragmas ask for -- or, where a loop carries a
floating-point accumulator, by the adder latency that Vitis would be forced
to use as II -- and adds each pipeline's depth once per entry. Every number it
produces is an ESTIMATE; csynth (hls/scripts/vitis_hls.tcl) is the authority.

Loop by loop (per decoder layer, L tokens, d = d_model, f = d_ff, H heads of
hd = d/H, P = QK_PAR MACs per cycle, fadd = float adder latency):

  linear  (qk_linear.h)    rows x cols flattened, PIPELINE II = n_in/P
                           -> L * n_out * n_in/P + depth_linear
      in_proj  n_in=d  n_out=3d;  out_proj d->d;  linear1 d->f;  linear2 f->d
  attention (qk_attention.h), per head:
      per query i (i+1 keys): load_q 1; scores II=1 -> (i+1) + depth_dot;
                  softmax_exp II=1 -> (i+1) + exp_latency; clear 1
      weighted    j x i full square, II=1 -> L*L + depth_fmac
      normalise   II=1 -> L + div_latency
  add+layernorm (qk_layernorm.h), twice per layer: token loop PIPELINE
      II = d/P -> L * d/P, plus a depth of two float sum chains
      (2*d*fadd: float adds are not reassociated) + sqrt + reciprocal
  top (qk_decoder.cpp): read and write L*d words over m_axi, II=1 each;
      the layer loop is not unrolled (layers run back to back).

Assumed latencies (cycles) default to what Vitis HLS typically schedules for
single-precision cores on UltraScale(+) near 200 MHz; at 80 MHz the cores need
fewer stages, so the same cycle count is pessimistic there. Change them in
:class:`Assumptions`.
"""
from __future__ import annotations

import dataclasses
import math

PAPER_LATENCY_MS = {"cartpole": (1.05, 80e6), "quadrotor": (1.73, 200e6)}
PAPER_SHAPES = {  # seq_len, d_model, n_head, d_ff, n_layers
    "cartpole": (61, 128, 4, 256, 3),
    "quadrotor": (101, 128, 4, 512, 3),
}
CLOCKS_HZ = (80e6, 200e6)


@dataclasses.dataclass(frozen=True)
class Assumptions:
    """Latencies the estimate assumes (cycles). ASSUMPTIONS, not measurements."""

    par: int = 16             # QK_PAR: MACs per cycle in every linear layer
    fadd: int = 4             # float add latency = II of a loop carrying a float sum
    depth_linear: int = 12    # fill of the linear pipeline (load, multiply, adder chain, store)
    depth_dot: int = 10       # fill of the q.k pipeline (hd-wide adder tree + convert + scale)
    depth_fmac: int = 8       # fill of the p*v pipeline
    exp_latency: int = 20     # float exp core
    div_latency: int = 16     # float reciprocal / divide core
    sqrt_latency: int = 16    # float sqrt core
    call_overhead: int = 4    # entering/leaving a sub-function or loop nest


@dataclasses.dataclass(frozen=True)
class Shape:
    seq_len: int
    d_model: int
    n_head: int
    d_ff: int
    n_layers: int

    @classmethod
    def of(cls, obj) -> "Shape":
        """From a tuple, a dict or anything with the five attributes (e.g. KernelDims)."""
        if isinstance(obj, Shape):
            return obj
        if isinstance(obj, (tuple, list)):
            return cls(*obj)
        if isinstance(obj, dict):
            return cls(**{f.name: obj[f.name] for f in dataclasses.fields(cls)})
        return cls(**{f.name: getattr(obj, f.name) for f in dataclasses.fields(cls)})


def linear_cycles(seq_len: int, n_in: int, n_out: int, a: Assumptions) -> int:
    if n_in % a.par:
        raise ValueError(f"QK_PAR={a.par} must divide n_in={n_in}")
    return seq_len * n_out * (n_in // a.par) + a.depth_linear + a.call_overhead


def attention_cycles(s: Shape, a: Assumptions) -> int:
    L = s.seq_len
    per_head = 0
    for i in range(L):
        keys = i + 1
        per_head += 1                                  # load_q (unrolled)
        per_head += keys + a.depth_dot                 # scores, II=1
        per_head += keys + a.exp_latency               # softmax_exp, II=1
        per_head += 1                                  # clear (unrolled)
    per_head += L * L + a.depth_fmac                   # weighted values, full square, II=1
    per_head += L + a.div_latency + a.depth_fmac       # normalise, II=1
    return s.n_head * per_head + a.call_overhead


def layernorm_cycles(s: Shape, a: Assumptions) -> int:
    if s.d_model % a.par:
        raise ValueError(f"QK_PAR={a.par} must divide d_model={s.d_model}")
    depth = 2 * s.d_model * a.fadd + a.sqrt_latency + a.div_latency + 4 * a.fadd
    return s.seq_len * (s.d_model // a.par) + depth + a.call_overhead


def estimate(shape, assumptions: Assumptions | None = None) -> dict:
    """ESTIMATED cycles of one MODE_DECODE call -> breakdown and totals.

    ``shape``: Shape, KernelDims, (seq_len, d_model, n_head, d_ff, n_layers) or a dict.
    """
    a = assumptions or Assumptions()
    s = Shape.of(shape)
    L, d, f = s.seq_len, s.d_model, s.d_ff
    per_layer = {
        "in_proj": linear_cycles(L, d, 3 * d, a),
        "attention": attention_cycles(s, a),
        "out_proj": linear_cycles(L, d, d, a),
        "layernorm1": layernorm_cycles(s, a),
        "linear1": linear_cycles(L, d, f, a),
        "linear2": linear_cycles(L, f, d, a),
        "layernorm2": layernorm_cycles(s, a),
    }
    layer_total = sum(per_layer.values())
    io = 2 * (L * d + a.depth_linear)  # read_tokens + write_tokens, II=1 over m_axi
    total = s.n_layers * layer_total + io + a.call_overhead
    macs = s.n_layers * (L * (3 * d * d + d * d + 2 * d * f) + 2 * d * (L * (L + 1) // 2))
    return {
        "label": "ESTIMATE (loop trip counts x II + pipeline depth; not a synthesis result)",
        "shape": dataclasses.asdict(s),
        "assumptions": dataclasses.asdict(a),
        "per_layer_cycles": per_layer,
        "io_cycles": io,
        "total_cycles": total,
        "macs": macs,
        "macs_per_cycle": macs / total,
        "latency_ms": {f"{hz / 1e6:g}MHz": 1e3 * total / hz for hz in CLOCKS_HZ},
    }


def par_needed(shape, target_cycles: float, assumptions: Assumptions | None = None) -> int | None:
    """Smallest QK_PAR (a divisor of d_model and d_ff) whose ESTIMATE fits ``target_cycles``, else None."""
    a = assumptions or Assumptions()
    s = Shape.of(shape)
    g = math.gcd(s.d_model, s.d_ff)
    for p in (p for p in range(1, g + 1) if g % p == 0):
        if estimate(s, dataclasses.replace(a, par=p))["total_cycles"] <= target_cycles:
            return p
    return None


def paper_comparison(pars=(16, 32, 64, 128), assumptions: Assumptions | None = None) -> list[dict]:
    """ESTIMATED latency of the paper's two shapes for several QK_PAR, beside the paper's figures."""
    a = assumptions or Assumptions()
    rows = []
    for system, shape in PAPER_SHAPES.items():
        paper_ms, paper_hz = PAPER_LATENCY_MS[system]
        for p in pars:
            est = estimate(shape, dataclasses.replace(a, par=p))
            rows.append({
                "system": system, "par": p, "total_cycles": est["total_cycles"],
                "estimate_ms_80MHz": est["latency_ms"]["80MHz"], "estimate_ms_200MHz": est["latency_ms"]["200MHz"],
                "attention_share": s_share(est, "attention"),
                "paper_ms": paper_ms, "paper_clock_MHz": paper_hz / 1e6,
                "estimate_ms_at_paper_clock": 1e3 * est["total_cycles"] / paper_hz,
            })
    return rows


def s_share(est: dict, part: str) -> float:
    layers = est["shape"]["n_layers"]
    return layers * est["per_layer_cycles"][part] / est["total_cycles"]


def _table(rows: list[dict]) -> str:
    head = "| system | QK_PAR | cycles (ESTIMATE) | ms @ 80 MHz | ms @ 200 MHz | attention share | paper |"
    lines = [head, "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['system']} | {r['par']} | {r['total_cycles']:,} | {r['estimate_ms_80MHz']:.2f} | "
                     f"{r['estimate_ms_200MHz']:.2f} | {100 * r['attention_share']:.0f}% | "
                     f"{r['paper_ms']} ms @ {r['paper_clock_MHz']:g} MHz |")
    return "\n".join(lines)


if __name__ == "__main__":  # python hls/cycle_model.py
    print("Quattro decoder kernel: cycle ESTIMATE (see the module docstring for what is assumed)\n")
    print(_table(paper_comparison()))
    for system, shape in PAPER_SHAPES.items():
        ms, hz = PAPER_LATENCY_MS[system]
        p = par_needed(shape, ms * 1e-3 * hz)
        print(f"\n{system}: smallest QK_PAR whose ESTIMATE meets the paper's {ms} ms @ {hz / 1e6:g} MHz: {p}")
