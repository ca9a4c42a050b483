"""Cycle and resource ESTIMATE of the HLS decoder kernel, read from its sources.

A paper model, not a synthesis report: csynth (hls/scripts/vitis_hls.tcl) is
the authority, and no synthesis tool has been run on this kernel. What it
reads from hls/ (``read_kernel``) and what it assumes are kept apart:

- read from the sources: every labelled loop's trip count (the bound and
  step of its ``for``), its nesting, its ``PIPELINE II`` and whether the
  nest around a pipeline is perfect (then HLS flattens it and the pipeline
  fills once); every ``ARRAY_PARTITION`` / ``ARRAY_RESHAPE``. The
  expressions (``CFG::reuse``, ``QK_PAR``...) are evaluated for one
  configuration with :func:`symbols`.
- the model's own tables: which function runs with which shape
  (``STAGES``: the call list of qk_decoder_layer.h, checked against it),
  what each pipelined loop reads per iteration (``READS``, checked against
  the partitions: :func:`partition_problems`), the operators a pipeline
  iteration holds (for DSP/LUT) and the latencies in :class:`Assumptions`.

Cycles of a pipelined loop = (iterations of the flattened nest) x II + its
depth. Depth is the latency of one iteration: fixed-point sums are adder
trees (integer adds reassociate), float sums are chains of ``fadd``-latency
adds (HLS keeps float order), charged by one function, ``float_chain``,
wherever they occur. Stages run one after another (no DATAFLOW), the layer
loop is not unrolled.
"""
from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

from quattro_ros.inference.fpga.params import DEFAULT_FIXED

PAPER_LATENCY_MS = {"cartpole": (1.05, 80e6), "quadrotor": (1.73, 200e6)}
PAPER_SHAPES = {  # seq_len, d_model, n_head, d_ff, n_layers: the paper's two decoders (tokens = 2T+1)
    "cartpole": (61, 128, 4, 256, 3),
    "quadrotor": (101, 128, 4, 512, 3),
}
CLOCKS_HZ = (80e6, 200e6)
LABEL = "ESTIMATE (loop trip counts x II + pipeline depth, resources by operator count; not a synthesis result)"


@dataclasses.dataclass(frozen=True)
class Part:
    """An FPGA's resources (from AMD's Kintex UltraScale+ product table, DS890)."""

    name: str
    dsp: int
    bram36: int
    uram: int
    lut: int
    ff: int


PART = Part("xcku15p-ffve1517-2-e (Kintex UltraScale+)", dsp=1968, bram36=984, uram=128, lut=522720, ff=1045440)


@dataclasses.dataclass(frozen=True)
class Assumptions:
    """Latencies (cycles) and costs the estimate assumes. ASSUMPTIONS, not measurements."""

    fadd: int = 4             # float add: latency of one link of a float adder chain
    fmul: int = 3
    fixed_mul: int = 2        # W <= 18: one DSP48E2
    exp_latency: int = 20
    div_latency: int = 16
    sqrt_latency: int = 16
    convert: int = 3          # fixed <-> float
    call_overhead: int = 4    # entering/leaving a function or loop nest
    axi_bits: int = 512       # m_axi data width (tokens; weights if streamed)
    # Costs per operator instance (Vitis defaults for UltraScale+: full-DSP float cores).
    dsp_fmul: int = 3
    dsp_fadd: int = 2
    dsp_exp: int = 7
    lut_fadd: int = 200
    lut_fmul: int = 100
    lut_exp: int = 900
    lut_div: int = 800
    lut_sqrt: int = 500
    lut_per_acc_bit: float = 1.0   # fixed adder trees: one LUT per accumulator bit per add
    lut_mul_per_bit2: float = 0.6  # a W x W multiplier in LUTs: ~0.6 W^2 LUTs (12 x 12: ~86)
    ff_per_lut: float = 1.5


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


@dataclasses.dataclass(frozen=True)
class Config:
    """One build: shape, number type (width 32 = float) and the kernel's parallelism macros."""

    shape: Shape
    width: int = DEFAULT_FIXED[0]
    int_bits: int = DEFAULT_FIXED[1]
    par: int = 16             # QK_PAR
    par_out: int = 1          # QK_PAR_OUT
    ln_par: int = 8           # QK_LN_PAR

    @property
    def fixed(self) -> bool:
        return self.width != 32 or self.int_bits != 0

    @property
    def container_bits(self) -> int:
        return next(b for b in (8, 16, 32, 64) if b >= self.width) if self.fixed else 32


# --- reading the kernel -------------------------------------------------------

KERNEL_FILES = ("include/qk_linear.h", "include/qk_attention.h", "include/qk_layernorm.h",
                "include/qk_feedforward.h", "include/qk_decoder_layer.h", "src/qk_decoder.cpp")


@dataclasses.dataclass
class Loop:
    file: str
    label: str
    bound: str          # the for's upper bound expression (``i < BOUND``)
    step: str           # its increment ("1" for ++)
    parent: str | None  # the enclosing labelled loop in the same function
    ii: str | None = None            # PIPELINE II expression
    pragmas: list = dataclasses.field(default_factory=list)
    perfect: bool = True             # the loop's body is nothing but its one inner loop


@dataclasses.dataclass(frozen=True)
class Partition:
    file: str
    variable: str
    kind: str           # "PARTITION" or "RESHAPE"
    factor: str | None  # None for complete
    dim: int


@dataclasses.dataclass
class Kernel:
    loops: dict         # "file:label" -> Loop
    partitions: list    # [Partition]
    calls: list         # function calls of decoder_layer, in order
    constants: list     # (name, expression) of qk_decoder.h's decoder_config, in order


_FOR = re.compile(r"for\s*\(\s*unsigned\s+(\w+)\s*=\s*[^;]+;"      # for (unsigned i = ...;
                  r"\s*\w+\s*(<=?)\s*([^;]+);"                       # i < BOUND;
                  r"\s*(?:\+\+\w+|\w+\s*\+=\s*([^)]+))\)")            # ++i or i += STEP)
_PRAGMA = re.compile(r"#pragma\s+HLS\s+(.*)")
_PART = re.compile(r"ARRAY_(PARTITION|RESHAPE)\s+variable\s*=\s*(\w+)\s+(?:cyclic\s+factor\s*=\s*(\S+)|complete)"
                   r"(?:\s+dim\s*=\s*(\d+))?")


def hls_root() -> Path:
    from quattro_ros.inference.fpga.build import hls_dir

    return hls_dir()


def read_kernel(root: Path | None = None) -> Kernel:
    """Loops, pipelines and partitions of the kernel sources under ``root`` (default: the package's hls/)."""
    root = Path(root) if root is not None else hls_root()
    loops, parts, calls = {}, [], []
    for rel in KERNEL_FILES:
        name = Path(rel).name
        lines = (root / rel).read_text().splitlines()
        stack: list[tuple[str, int]] = []  # (loop key, brace depth at its body)
        depth, label, last = 0, None, None
        for raw in lines:
            line = raw.split("//")[0].strip()
            m = re.fullmatch(r"(\w+):", line)
            if m:
                label = m.group(1)
                continue
            f = _FOR.search(line)
            if f and label:
                key = f"{name}:{label}"
                if f.group(2) == "<=":
                    raise ValueError(f"{key}: a '<=' bound is not a trip count the model can read ({line})")
                parent = stack[-1][0] if stack else None
                loops[key] = Loop(name, label, f.group(3).strip(), (f.group(4) or "1").strip(), parent)
                if "{" in line:
                    stack.append((key, depth + 1))
                last, label = key, None
            p = _PRAGMA.match(line)
            if p and last is not None and stack and stack[-1][0] == last:
                text = " ".join(p.group(1).split())
                loops[last].pragmas.append(text)
                ii = re.fullmatch(r"PIPELINE II = (.+)", text)
                if ii:
                    loops[last].ii = ii.group(1)
            pm = _PART.search(line)
            if pm:
                parts.append(Partition(name, pm.group(2), pm.group(1), pm.group(3), int(pm.group(4) or 1)))
            if name == "qk_decoder_layer.h":
                calls += re.findall(r"^(\w+)<", line)
            depth += line.count("{") - line.count("}")
            while stack and depth < stack[-1][1]:
                stack.pop()
    for key, loop in loops.items():
        # Flattened by HLS when it holds a single inner loop (statements beside it are not checked).
        loop.perfect = sum(v.parent == key for v in loops.values()) <= 1
    header = (root / "include" / "qk_decoder.h").read_text()
    config = header[header.index("struct decoder_config"):]
    constants = re.findall(r"static const unsigned (\w+) = ([^;]+);", config[:config.index("};")])
    return Kernel(loops, parts, calls, constants)


def symbols(cfg: Config, kernel: Kernel, n_in: int | None = None, n_out: int | None = None) -> dict:
    """Values of the names the kernel's loop bounds and pragmas use, for one configuration: the build
    macros, then decoder_config's constants evaluated as qk_decoder.h defines them, then a linear's."""
    s = cfg.shape
    env = {"QK_SEQ_LEN": s.seq_len, "QK_D_MODEL": s.d_model, "QK_N_HEAD": s.n_head, "QK_D_FF": s.d_ff,
           "QK_N_LAYERS": s.n_layers, "QK_PAR": cfg.par, "QK_PAR_OUT": cfg.par_out, "QK_LN_PAR": cfg.ln_par}
    for name, expr in kernel.constants:
        env[name] = evaluate(expr, env)
    if n_in is not None:  # linear_shape (qk_linear.h)
        env.update(n_in=n_in, n_out=n_out, reuse=n_in // cfg.par)
    return env


def evaluate(expr: str, env: dict) -> int:
    """A kernel expression (``CFG::reuse``, ``cfg::d_model``, ``2 * CFG::d_model``, ``QK_PAR``) -> int."""
    text = re.sub(r"\b(?:CFG|cfg)::", "", expr)
    if not re.fullmatch(r"[\w\s*+/()<>=?:-]+", text):
        raise ValueError(f"cannot evaluate kernel expression {expr!r}")
    cond = re.fullmatch(r"(.+?)\?(.+?):(.+)", text)  # C's a ? b : c
    if cond:
        text = f"({cond.group(2)}) if ({cond.group(1)}) else ({cond.group(3)})"
    try:
        return int(eval(text.replace("/", "//"), {"__builtins__": {}}, env))  # noqa: S307 - names checked above
    except NameError as exc:
        raise ValueError(f"kernel expression {expr!r}: {exc}") from exc


def trips(loop: Loop, env: dict) -> int:
    return -(-evaluate(loop.bound, env) // evaluate(loop.step, env))


# --- the model's tables ---------------------------------------------------------

def float_chain(n: int, a: Assumptions) -> int:
    """Latency of n float adds in sequence (HLS does not reassociate float sums)."""
    return n * a.fadd


def adder_tree(n: int) -> int:
    return max(1, math.ceil(math.log2(max(n, 2))))


def stages(cfg: Config, kernel: Kernel) -> list[tuple[str, str, dict]]:
    """(stage, function, its shape symbols) of one decoder layer, in call order (qk_decoder_layer.h)."""
    s = cfg.shape
    d, f = s.d_model, s.d_ff
    env = symbols(cfg, kernel)
    lin = lambda n_in, n_out: symbols(cfg, kernel, n_in, n_out)  # noqa: E731
    return [("in_proj", "linear", lin(d, 3 * d)), ("attention", "causal_attention", env),
            ("out_proj", "linear", lin(d, d)), ("layernorm1", "add_layernorm", env),
            ("linear1", "linear", lin(d, f)), ("linear2", "linear", lin(f, d)),
            ("layernorm2", "add_layernorm", env)]


# The calls of qk_decoder_layer.h that `stages` describes (feedforward holds linear1 and linear2).
LAYER_CALLS = ["linear", "causal_attention", "linear", "add_layernorm", "feedforward", "add_layernorm"]

# Pipelined loop -> the file holding it.
PIPELINES = {
    "linear": ["qk_linear.h:tiles"],
    "causal_attention": ["qk_attention.h:scores", "qk_attention.h:rows", "qk_attention.h:normalise"],
    "add_layernorm": ["qk_layernorm.h:tokens"],
    "io": ["qk_decoder.cpp:read_words", "qk_decoder.cpp:write_words"],
}

# What a pipeline iteration reads: (parameter, array it is bound to, dimension indexed in parallel, words).
# Words are expressions in the loop's symbols; the partition check needs banks x ports >= words / II.
READS = {
    "qk_linear.h:tiles": [("x", ("x", "heads", "hidden"), "n_in"), ("w", ("g_in_proj_w", "g_out_proj_w",
                          "g_linear1_w", "g_linear2_w"), "par_out * n_in"),
                          ("b", ("g_in_proj_b", "g_out_proj_b", "g_linear1_b", "g_linear2_b"), "par_out")],
    "qk_attention.h:scores": [("qkv", ("qkv",), "2 * d_model")],
    "qk_attention.h:rows": [("qkv", ("qkv",), "d_model"), ("score", ("score",), "n_head * row_par"),
                            ("row_max", ("row_max",), "n_head * row_par"), ("acc", ("acc",), "d_model * row_par"),
                            ("total", ("total",), "n_head * row_par")],
    "qk_attention.h:normalise": [("acc", ("acc",), "d_model"), ("total", ("total",), "n_head")],
    "qk_layernorm.h:tokens": [("x", ("x",), "d_model"), ("b", ("branch",), "d_model"),
                              ("gamma", ("g_norm1_w", "g_norm2_w"), "d_model"),
                              ("beta", ("g_norm1_b", "g_norm2_b"), "d_model")],
}


def banks(kernel: Kernel, variable: str, env: dict) -> int:
    """Memory banks of an array: the product of its partition factors (complete: the dimension's size)."""
    sizes = ARRAY_DIMS.get(variable)
    n = 1
    for p in kernel.partitions:
        if p.variable != variable:
            continue
        if p.factor is None:
            n *= evaluate(sizes[p.dim - 1], env)
        else:  # cyclic PARTITION: factor banks; RESHAPE packs factor words into one: the same bandwidth
            n *= evaluate(p.factor, env)
    return n


# Array shapes (for complete partitions and memory sizing), as the kernel declares them.
ARRAY_DIMS = {
    "score": ("n_head", "seq_len", "seq_len"), "row_max": ("n_head", "seq_len"),
    "acc": ("n_head", "seq_len", "head_dim"), "total": ("n_head", "seq_len"), "m": ("n_head",),
}


def partition_problems(kernel: Kernel, cfg: Config) -> list[str]:
    """Every array read in a pipelined loop with fewer banks x 2 ports than words per cycle it needs."""
    problems = []
    for stage, func, env in stages(cfg, kernel) + [("io", "io", symbols(cfg, kernel))]:
        for key in PIPELINES[func]:
            loop = kernel.loops[key]
            ii = evaluate(loop.ii, env)
            for param, arrays, words in READS.get(key, []):
                need = math.ceil(evaluate(words, env) / ii)
                for array in arrays:
                    have = 2 * banks(kernel, array, env)  # dual-port memories
                    if have < need:
                        problems.append(f"{stage}: {key} reads {need} words/cycle of {array} ({param}), "
                                        f"its partitioning gives {have}")
    return sorted(set(problems))


# --- cycles ---------------------------------------------------------------------

def pipeline_cycles(kernel: Kernel, key: str, env: dict, depth: int) -> int:
    """Iterations of the flattened nest around pipeline ``key`` x II + depth."""
    loop = kernel.loops[key]
    iterations = trips(loop, env)
    parent = loop.parent
    entries = 1
    while parent is not None:
        outer = kernel.loops[parent]
        if outer.perfect:
            iterations *= trips(outer, env)
        else:
            entries *= trips(outer, env)
        parent = outer.parent
    return entries * (iterations * evaluate(loop.ii, env) + depth)


def depths(cfg: Config, a: Assumptions) -> dict:
    """Latency of one iteration of each pipeline (cycles)."""
    s = cfg.shape
    hd = s.d_model // s.n_head
    if cfg.fixed:
        lin = lambda n_in: a.fixed_mul + adder_tree(n_in) + 2  # noqa: E731 - multiply, tree, round, store
    else:
        lin = lambda n_in: a.fmul + float_chain(n_in, a) + 2  # noqa: E731
    return {
        "qk_linear.h:tiles": lin,
        "qk_attention.h:scores": a.fixed_mul + adder_tree(hd) + a.convert + a.fmul + 2,
        "qk_attention.h:rows": a.fadd + a.exp_latency + a.fmul + a.fadd + 2,
        "qk_attention.h:normalise": a.div_latency + a.fmul + 2,
        "qk_layernorm.h:tokens": (a.convert + a.fadd + float_chain(s.d_model, a) + a.div_latency
                                  + a.fadd + a.fmul + float_chain(s.d_model, a) + a.div_latency + a.fadd
                                  + a.sqrt_latency + a.div_latency + a.fadd + 2 * a.fmul + a.fadd + a.convert),
        "qk_decoder.cpp:read_words": 12,
        "qk_decoder.cpp:write_words": 12,
    }


def io_words_per_cycle(cfg: Config, a: Assumptions) -> int:
    return min(cfg.par, a.axi_bits // cfg.container_bits)


def estimate(shape, assumptions: Assumptions | None = None, cfg: Config | None = None,
             kernel: Kernel | None = None, part: Part = PART) -> dict:
    """ESTIMATED cycles and resources of one MODE_DECODE call.

    ``shape``: Shape, KernelDims, (seq_len, d_model, n_head, d_ff, n_layers) or a dict; ``cfg`` the
    number type and parallelism (default ``Config(shape)``: ap_fixed ``DEFAULT_FIXED``, 16 x 1).
    """
    a = assumptions or Assumptions()
    s = Shape.of(shape)
    cfg = dataclasses.replace(cfg, shape=s) if cfg is not None else Config(s)
    kernel = kernel or read_kernel()
    dep = depths(cfg, a)
    per_layer = {}
    for stage, func, env in stages(cfg, kernel):
        total = a.call_overhead
        for key in PIPELINES[func]:
            d = dep[key](env["n_in"]) if callable(dep[key]) else dep[key]
            total += pipeline_cycles(kernel, key, env, d)
        per_layer[stage] = total
    res = resources(kernel, cfg, a, part)
    env = symbols(cfg, kernel)
    io_env = {**env, "par": io_words_per_cycle(cfg, a)}  # a wider burst than the bus is served at bus width
    io = sum(pipeline_cycles(kernel, k, io_env, dep[k]) for k in PIPELINES["io"])
    layer_total = sum(per_layer.values())
    if not res["weights_on_chip"]:
        # Weights from DDR (model only, see resources()): tokens are the linears' outer loop, so every
        # token re-reads the layer's weights and the linears wait for the bus.
        words = sum(env_["n_in"] * env_["n_out"] for _, f, env_ in stages(cfg, kernel) if f == "linear")
        stream = math.ceil(s.seq_len * words * cfg.container_bits / a.axi_bits)
        lin = sum(v for k, v in per_layer.items() if k in ("in_proj", "out_proj", "linear1", "linear2"))
        layer_total += max(0, stream - lin)
    total = s.n_layers * layer_total + io + a.call_overhead
    L, d, f = s.seq_len, s.d_model, s.d_ff
    macs = s.n_layers * (L * (3 * d * d + d * d + 2 * d * f) + 2 * d * (L * (L + 1) // 2))
    return {
        "label": LABEL,
        "shape": dataclasses.asdict(s),
        "config": {"width": cfg.width, "int_bits": cfg.int_bits, "number_type": "fixed" if cfg.fixed else "float",
                   "par": cfg.par, "par_out": cfg.par_out, "ln_par": cfg.ln_par},
        "assumptions": dataclasses.asdict(a),
        "per_layer_cycles": per_layer,
        "io_cycles": io,
        "total_cycles": total,
        "macs": macs,
        "macs_per_cycle": macs / total,
        "latency_ms": {f"{hz / 1e6:g}MHz": 1e3 * total / hz for hz in CLOCKS_HZ},
        "resources": res,
    }


# --- resources ------------------------------------------------------------------

BRAM18_MODES = ((16384, 1), (8192, 2), (4096, 4), (2048, 9), (1024, 18), (512, 36))
LUTRAM_BITS = 1024  # a bank this small goes to LUTRAM / registers, not BRAM


def bram18(width_bits: int, depth: int) -> int:
    """BRAM18 blocks for one bank of ``depth`` words of ``width_bits``, in the best aspect ratio."""
    return min(math.ceil(depth / dd) * math.ceil(width_bits / w) for dd, w in BRAM18_MODES)


def memories(cfg: Config) -> list[tuple[str, int, int, int]]:
    """(array, banks, bank width in bits, bank depth) of every on-chip memory of the kernel."""
    s = cfg.shape
    L, d, f, H, n = s.seq_len, s.d_model, s.d_ff, s.n_head, s.n_layers
    W, part = (cfg.width if cfg.fixed else 32), max(cfg.par, cfg.par_out)
    out = []
    for name, rows, cols in (("g_in_proj_w", 3 * d, d), ("g_out_proj_w", d, d), ("g_linear1_w", f, d),
                             ("g_linear2_w", d, f)):
        # partition rows by par_out, reshape columns by par: par_out banks of par-word-wide words
        out.append((name, cfg.par_out, cfg.par * W, n * rows * cols // (cfg.par * cfg.par_out)))
    for name, size, k in (("g_in_proj_b", 3 * d, cfg.par_out), ("g_out_proj_b", d, cfg.par_out),
                          ("g_linear1_b", f, cfg.par_out), ("g_linear2_b", d, cfg.par_out),
                          ("g_norm1_w", d, cfg.ln_par), ("g_norm1_b", d, cfg.ln_par),
                          ("g_norm2_w", d, cfg.ln_par), ("g_norm2_b", d, cfg.ln_par)):
        out.append((name, k, W, n * size // k))
    out += [("x", part, W, L * d // part), ("qkv", d, W, 3 * L), ("heads", d, W, L),
            ("branch", part, W, L * d // part), ("hidden", part, W, L * f // part),
            ("score", H, 32, L * L), ("row_max", H, 32, L), ("acc", H * (d // H), 32, L), ("total", H, 32, L)]
    return out


def resources(kernel: Kernel, cfg: Config, a: Assumptions, part: Part = PART) -> dict:
    """DSP, BRAM36 (no URAM is used), rough LUT/FF of one configuration, and whether it fits ``part``."""
    s = cfg.shape
    d, H = s.d_model, s.n_head
    hd = d // H
    acc_bits = 2 * cfg.width + 8 if cfg.fixed else 32
    mul_dsp = (1 if cfg.width <= 18 else 2 if cfg.width <= 27 else 4) if cfg.fixed else a.dsp_fmul
    dsp = lut = 0
    # Four linear instances (in_proj, out_proj, linear1, linear2: four template instances, not shared);
    # the kernel binds their fixed-point multipliers to LUTs when its BIND_OP pragma says so.
    macs = cfg.par * cfg.par_out
    fabric = any("impl = fabric" in p for p in kernel.loops["qk_linear.h:chunks"].pragmas)
    for _ in range(4):
        if cfg.fixed:
            dsp += 0 if fabric else macs * mul_dsp
            lut += macs * (acc_bits * a.lut_per_acc_bit + (a.lut_mul_per_bit2 * cfg.width ** 2 if fabric else 0))
        else:
            dsp += macs * (a.dsp_fmul + a.dsp_fadd)
            lut += macs * (a.lut_fmul + a.lut_fadd)
    # Attention: d fixed multipliers for q.k, one scale multiply per head; per head and row lane an
    # exp, hd float multiply-adds and one add for the weighted sum; per head a divider and
    # hd / norm_reuse multipliers to normalise.
    env = symbols(cfg, kernel)
    rows, norm_mul = env["row_par"], d // env["norm_reuse"]
    dsp += d * (mul_dsp if cfg.fixed else a.dsp_fmul) + H * a.dsp_fmul
    dsp += rows * H * (a.dsp_exp + hd * (a.dsp_fmul + a.dsp_fadd) + a.dsp_fadd) + norm_mul * a.dsp_fmul
    lut += rows * H * (a.lut_exp + hd * (a.lut_fmul + a.lut_fadd) + a.lut_fadd) + H * a.lut_div
    lut += norm_mul * a.lut_fmul
    lut += d * acc_bits * a.lut_per_acc_bit
    # Layer norm (two instances): the d elements of a token in d/ln_par cycles; per element lane
    # 5 adds/subtracts and 3 multiplies, per instance a divider, a sqrt and two float divisions.
    for _ in range(2):
        dsp += cfg.ln_par * (5 * a.dsp_fadd + 3 * a.dsp_fmul)
        lut += cfg.ln_par * (5 * a.lut_fadd + 3 * a.lut_fmul) + 3 * a.lut_div + a.lut_sqrt
    blocks = {}
    lutram_bits = 0
    for name, nb, width, depth in memories(cfg):
        if width * depth <= LUTRAM_BITS:
            lutram_bits += nb * width * depth
            continue
        blocks[name] = nb * bram18(width, depth)
    weight_names = [n for n in blocks if n.startswith("g_")]
    bram36 = math.ceil(sum(blocks.values()) / 2)
    weights_bram36 = math.ceil(sum(blocks[n] for n in weight_names) / 2)
    lut += lutram_bits / 64  # LUTRAM: 64 bits per LUT
    on_chip = bram36 <= part.bram36
    if not on_chip:  # weights streamed from DDR instead (an ESTIMATE only: the kernel has no streaming path)
        bram36 -= weights_bram36
    lut = int(lut * 1.15)  # control, muxes, address logic
    ff = int(lut * a.ff_per_lut)
    fits = dsp <= part.dsp and bram36 <= part.bram36 and lut <= part.lut and ff <= part.ff
    return {"part": part.name, "dsp": dsp, "bram36": bram36, "weights_bram36": weights_bram36 if on_chip else 0,
            "uram": 0, "lut": lut, "ff": ff, "weights_on_chip": on_chip, "fits": fits,
            "utilisation": {"dsp": dsp / part.dsp, "bram36": bram36 / part.bram36, "lut": lut / part.lut,
                            "ff": ff / part.ff}}


# --- reports ----------------------------------------------------------------------

# The configurations the report lists: the old default, and the latency-oriented builds per system.
REPORT_PARALLELISM = ((16, 1), (16, 8), (32, 8), (32, 16))
LATENCY_BUILD = (32, 16)  # (par, par_out) of the build that meets both paper targets in this estimate


def configurations(width=DEFAULT_FIXED, parallelism=REPORT_PARALLELISM, assumptions: Assumptions | None = None,
                   kernel: Kernel | None = None) -> list[dict]:
    """One flat row per (system, parallelism) for the paper's two shapes (``--json``)."""
    kernel = kernel or read_kernel()
    rows = []
    for system, shape in PAPER_SHAPES.items():
        paper_ms, paper_hz = PAPER_LATENCY_MS[system]
        for par, par_out in parallelism:
            cfg = Config(Shape.of(shape), width[0], width[1], par, par_out)
            est = estimate(shape, assumptions, cfg, kernel)
            r = est["resources"]
            rows.append({
                "label": "ESTIMATE", "system": system, "width": f"ap_fixed<{width[0]},{width[1]}>",
                "parallelism": f"{par}x{par_out}", "par": par, "par_out": par_out, "ln_par": cfg.ln_par,
                "cycles": est["total_cycles"], "ms_at_paper_clock": 1e3 * est["total_cycles"] / paper_hz,
                "paper_clock_MHz": paper_hz / 1e6, "paper_ms": paper_ms,
                "target_cycles": round(paper_ms * 1e-3 * paper_hz),
                "dsp": r["dsp"], "bram": r["bram36"], "uram": r["uram"], "lut": r["lut"], "ff": r["ff"],
                "weights_on_chip": r["weights_on_chip"], "fits": r["fits"], "part": r["part"],
                "per_layer_cycles": est["per_layer_cycles"],
            })
    return rows


def markdown_table(rows: list[dict]) -> str:
    head = ("| system | parallelism | cycles (ESTIMATE) | ms at paper clock | paper | DSP | BRAM36 | LUT | FF "
            "| fits |")
    lines = [head, "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['system']} | {r['parallelism']} | {r['cycles']:,} | {r['ms_at_paper_clock']:.2f} at "
                     f"{r['paper_clock_MHz']:g} MHz | {r['paper_ms']} ms ({r['target_cycles']:,} cycles) | "
                     f"{r['dsp']:,} | {r['bram']:,} | {r['lut']:,} | {r['ff']:,} | "
                     f"{'yes' if r['fits'] else 'no'} |")
    return "\n".join(lines)


def report(rows: list[dict]) -> str:
    """The markdown of ``python hls/cycle_model.py``: the table, the targets, the partition check."""
    kernel = read_kernel()
    problems = sorted({p for r in rows for p in partition_problems(
        kernel, Config(Shape.of(PAPER_SHAPES[r["system"]]), par=r["par"], par_out=r["par_out"]))})
    lines = [f"Quattro decoder kernel, {rows[0]['width']}: {LABEL}. Part: {PART.name} "
             f"({PART.dsp:,} DSP, {PART.bram36:,} BRAM36, {PART.uram} URAM, {PART.lut:,} LUT, {PART.ff:,} FF).",
             "", markdown_table(rows), ""]
    for system in PAPER_SHAPES:
        ok = [r for r in rows if r["system"] == system and r["fits"] and r["cycles"] <= r["target_cycles"]]
        half = [r for r in ok if 2 * r["cycles"] <= r["target_cycles"]]
        lines.append(f"- {system}: paper target {rows[0]['width']} met (and fitting the part) by "
                     f"{', '.join(r['parallelism'] for r in ok) or 'none'}; half the target by "
                     f"{', '.join(r['parallelism'] for r in half) or 'none'}.")
    lines.append(f"- partition check (every array read in a pipeline has banks for its II): "
                 f"{'; '.join(problems) if problems else 'passes for every configuration above'}.")
    return "\n".join(lines)


README_MARKERS = ("<!-- cycle_model:start -->", "<!-- cycle_model:end -->")


def with_report(readme: str, report_text: str) -> str:
    """``readme`` with the text between README_MARKERS replaced by ``report_text``."""
    start, end = README_MARKERS
    head, rest = readme.split(start, 1)
    _old, tail = rest.split(end, 1)
    return f"{head}{start}\n{report_text}\n{end}{tail}"
