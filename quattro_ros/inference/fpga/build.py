"""Building the HLS kernel's C simulation: sources, compiler, ap_types, cache.

``build_cosim_library`` compiles ``hls/src/qk_decoder.cpp`` and
``hls/src/qk_bridge.cpp`` for one kernel shape, number type and parallelism
into a shared library, cached under ``$QUATTRO_HLS_CACHE`` (default
``~/.cache/quattro_ros/hls``) by a hash of everything that goes into it. The
cosim transport (``transports``) loads what it builds.
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
from pathlib import Path

from quattro_ros import shared_library
from quattro_ros.inference.fpga.layout import FpgaError, KernelDims, config_header

HLS_DIR_ENV = "QUATTRO_HLS_DIR"          # where the kernel sources are (default: the repo's hls/)
CACHE_ENV = "QUATTRO_HLS_CACHE"          # where built libraries go (default ~/.cache/quattro_ros/hls)
AP_TYPES_ENV = "QUATTRO_AP_TYPES"        # folder holding ap_fixed.h (default: hls4ml's copy, or Vitis's)
CXX_ENV = "CXX"

ABI_VERSION = 2  # qk_dims' field list (hls/src/qk_bridge.cpp)
SOURCES = ("include/qk_types.h", "include/qk_csim_fast.h", "include/qk_linear.h", "include/qk_attention.h",
           "include/qk_layernorm.h", "include/qk_feedforward.h", "include/qk_decoder_layer.h",
           "include/qk_decoder.h", "src/qk_decoder.cpp", "src/qk_bridge.cpp")


def hls_dir() -> Path:
    """The kernel sources: $QUATTRO_HLS_DIR, the source tree's hls/, or an installed share/quattro_ros/hls."""
    env = os.environ.get(HLS_DIR_ENV)
    if env:
        return Path(env)
    from quattro_ros import paths

    for cand in paths._candidates("hls"):
        if (cand / "src" / "qk_decoder.cpp").is_file():
            return cand
    raise FpgaError(f"cannot find the HLS kernel sources (hls/src/qk_decoder.cpp); set {HLS_DIR_ENV}")


def cache_root() -> Path:
    return shared_library.cache_root(CACHE_ENV, "hls")


def ap_types_dir() -> Path:
    """Folder with ``ap_fixed.h``: $QUATTRO_AP_TYPES, hls4ml's templates, or $XILINX_HLS/include."""
    cands = []
    if os.environ.get(AP_TYPES_ENV):
        cands.append(Path(os.environ[AP_TYPES_ENV]))
    # hls4ml is located, not imported: importing it pulls in Keras converters.
    spec = importlib.util.find_spec("hls4ml")
    if spec is not None and spec.submodule_search_locations:
        for loc in spec.submodule_search_locations:
            cands.append(Path(loc) / "templates" / "vivado" / "ap_types")
    if os.environ.get("XILINX_HLS"):
        cands.append(Path(os.environ["XILINX_HLS"]) / "include")
    for c in cands:
        if (c / "ap_fixed.h").is_file():
            return c
    raise FpgaError("fixed-point builds need the ap_types headers (ap_fixed.h); looked in "
                    f"{', '.join(map(str, cands)) or 'nothing'}. pip install hls4ml, or set {AP_TYPES_ENV}")


def find_compiler() -> str:
    cxx = os.environ.get(CXX_ENV) or shutil.which("g++") or shutil.which("c++") or shutil.which("clang++")
    if not cxx or not (shutil.which(cxx) or Path(cxx).is_file()):
        raise FpgaError("the 'cosim' FPGA transport compiles hls/ with a C++17 compiler and found none "
                        f"(looked for ${CXX_ENV}, g++, c++, clang++). Install g++ (e.g. apt install g++) "
                        "or pick another fpga_transport")
    return cxx


def number_type_flags(number_type: str, width: int | None, int_bits: int | None) -> list[str]:
    if number_type == "float":
        return []
    if number_type == "fixed":
        if not width or int_bits is None or not (0 < int_bits < width <= 64):
            raise FpgaError(f"fixed point needs 0 < int_bits < width <= 64, got width={width} int_bits={int_bits}")
        return ["-DQK_FIXED=1", f"-DQK_W={int(width)}", f"-DQK_I={int(int_bits)}"]
    raise FpgaError(f"number_type must be 'float' or 'fixed', got {number_type!r}")


def build_cosim_library(dims: KernelDims, number_type: str = "float", width: int | None = None,
                        int_bits: int | None = None, par: int = 16, cache_dir=None, opt: str = "-O3",
                        extra_flags=(), par_out: int = 1) -> Path:
    """Compile the kernel + bridge for ``dims`` into a cached shared library.

    The cache key hashes the generated config, every kernel source, the
    number-type flags, the compiler and its version, so an edit to hls/ or a
    new checkpoint shape rebuilds and anything else is reused. Concurrent
    builders are safe: each compiles into a private temp file and renames it
    into place.
    """
    src = hls_dir()
    cxx = find_compiler()
    flags = ["-std=c++17", opt, "-fPIC", "-shared", f"-DQK_PAR={int(par)}", f"-DQK_PAR_OUT={int(par_out)}",
             "-fvisibility=hidden", "-Wl,-Bsymbolic",
             "-Wall", "-Wno-unknown-pragmas", "-Wno-unused-label"]
    flags += number_type_flags(number_type, width, int_bits)
    flags += list(extra_flags)  # e.g. -DQK_CSIM_FAST=0: the plain ap_fixed loops (tests)
    includes = [f"-I{src / 'include'}"]
    if number_type == "fixed":
        includes.append(f"-isystem{ap_types_dir()}")
    header = config_header(dims, "the fpga backend's cosim transport")

    h = hashlib.sha256()
    h.update(header.encode())
    for rel in SOURCES:
        h.update(rel.encode())
        h.update((src / rel).read_bytes())
    h.update(" ".join(flags).encode())
    h.update(cxx.encode() + shared_library.compiler_version(cxx, "C++ compiler", FpgaError).encode())
    key = h.hexdigest()[:16]
    tag = "float" if number_type == "float" else f"fixed{width}_{int_bits}"
    out_dir = Path(cache_dir) if cache_dir else cache_root()
    out_dir = out_dir / f"L{dims.seq_len}_d{dims.d_model}_h{dims.n_head}_f{dims.d_ff}_n{dims.n_layers}_{tag}_{key}"
    lib = out_dir / "libquattro_decoder.so"
    if lib.is_file():
        return lib

    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "quattro_config.h").write_text(header)
    return shared_library.compile_into(
        lib, lambda out: [cxx, *flags, *includes, f"-I{out_dir}", str(src / "src" / "qk_decoder.cpp"),
                          str(src / "src" / "qk_bridge.cpp"), "-o", out],
        "the HLS C-simulation", FpgaError, timeout=600)
