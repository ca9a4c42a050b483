"""Ways to reach the HLS decoder kernel: C simulation, PYNQ, XRT.

Every transport takes the decoder's input tokens ``h [B, L, d]`` (float32)
and returns ``decode(h)`` of the same shape, and reports the dimensions it
was built for (:class:`~quattro_ros.inference.fpga_layout.KernelDims`) so the
backend can refuse a kernel built for another checkpoint.

- :class:`CosimTransport` compiles ``hls/`` with g++ into a shared library
  (once per config, number type and source version; cached) and calls it
  through ctypes. This is a *simulation* of the kernel's arithmetic, not of
  its timing.
- :class:`PynqTransport` drives the IP on a Zynq/Kria board through PYNQ.
- :class:`XrtTransport` drives it as an Alveo/Versal kernel through pyxrt.

Without the package, bitstream or device, the board transports fail at
construction with an :class:`FpgaError` that says which.
"""
from __future__ import annotations

import ctypes
import hashlib
import importlib.util
import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from quattro_ros.inference.fpga_layout import (
    FpgaError,
    KernelDims,
    config_header,
    fixed_container,
    from_fixed,
    to_fixed,
)

HLS_DIR_ENV = "QUATTRO_HLS_DIR"          # where the kernel sources are (default: the repo's hls/)
CACHE_ENV = "QUATTRO_HLS_CACHE"          # where built libraries go (default ~/.cache/quattro_ros/hls)
AP_TYPES_ENV = "QUATTRO_AP_TYPES"        # folder holding ap_fixed.h (default: hls4ml's copy, or Vitis's)
CXX_ENV = "CXX"

ABI_VERSION = 1
SOURCES = ("include/qk_types.h", "include/qk_csim_fast.h", "include/qk_linear.h", "include/qk_attention.h",
           "include/qk_layernorm.h", "include/qk_feedforward.h", "include/qk_decoder_layer.h",
           "include/qk_decoder.h", "src/qk_decoder.cpp", "src/qk_bridge.cpp")


# --- locating things ---------------------------------------------------------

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
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "quattro_ros" / "hls"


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


# --- building the C-simulation library -------------------------------------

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
                        extra_flags=()) -> Path:
    """Compile the kernel + bridge for ``dims`` into a cached shared library.

    The cache key hashes the generated config, every kernel source, the
    number-type flags, the compiler and its version, so an edit to hls/ or a
    new checkpoint shape rebuilds and anything else is reused. Concurrent
    builders are safe: each compiles into a private temp file and renames it
    into place.
    """
    src = hls_dir()
    cxx = find_compiler()
    flags = ["-std=c++17", opt, "-fPIC", "-shared", f"-DQK_PAR={int(par)}",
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
    try:
        version = subprocess.run([cxx, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError) as exc:
        raise FpgaError(f"the C++ compiler {cxx} does not run: {exc}") from exc
    h.update(cxx.encode() + version.encode())
    key = h.hexdigest()[:16]
    tag = "float" if number_type == "float" else f"fixed{width}_{int_bits}"
    out_dir = Path(cache_dir) if cache_dir else cache_root()
    out_dir = out_dir / f"L{dims.seq_len}_d{dims.d_model}_h{dims.n_head}_f{dims.d_ff}_n{dims.n_layers}_{tag}_{key}"
    lib = out_dir / "libquattro_decoder.so"
    if lib.is_file():
        return lib

    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "quattro_config.h").write_text(header)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=out_dir)
    os.close(fd)
    cmd = [cxx, *flags, *includes, f"-I{out_dir}", str(src / "src" / "qk_decoder.cpp"),
           str(src / "src" / "qk_bridge.cpp"), "-o", tmp]
    (out_dir / "build_command.txt").write_text(" ".join(cmd) + "\n")
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    except subprocess.TimeoutExpired as exc:
        os.unlink(tmp)
        raise FpgaError(f"compiling the HLS C-simulation timed out after 600 s: {' '.join(cmd)}") from exc
    if proc.returncode != 0:
        os.unlink(tmp)
        raise FpgaError(f"compiling the HLS C-simulation failed ({' '.join(cmd)}):\n{proc.stderr[-4000:]}")
    os.replace(tmp, lib)
    return lib


# --- the transports ---------------------------------------------------------

class Transport:
    """Interface: ``dims``, ``load_weights(flat)``, ``decode(h)``, ``info()``, ``close()``."""

    name = "abstract"
    dims: KernelDims

    def load_weights(self, flat: np.ndarray) -> None:
        raise NotImplementedError

    def decode(self, h: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def info(self) -> dict:
        return {"transport": self.name, "dims": self.dims.as_dict()}

    def close(self) -> None:
        pass


# The kernel keeps its weights in globals (its on-chip memories), so one
# loaded library holds one model's weights. Remember who loaded them last.
_LIB_OWNERS: dict[str, int] = {}
_LIB_LOCK = threading.Lock()


class CosimTransport(Transport):
    """The HLS C++ compiled natively and called through ctypes (a simulation)."""

    name = "cosim"

    def __init__(self, dims: KernelDims, number_type: str = "float", width: int | None = None,
                 int_bits: int | None = None, par: int = 16, cache_dir=None, library=None):
        self.number_type = number_type
        self.width, self.int_bits = (width, int_bits) if number_type == "fixed" else (32, 0)
        t0 = time.perf_counter()
        self.library = Path(library) if library else build_cosim_library(
            dims, number_type, width, int_bits, par, cache_dir)
        self.build_s = time.perf_counter() - t0
        lib = ctypes.CDLL(str(self.library))
        lib.qk_dims.argtypes = [ctypes.POINTER(ctypes.c_int), ctypes.c_int]
        lib.qk_dims.restype = ctypes.c_int
        lib.qk_weight_words.restype = ctypes.c_long
        lib.qk_build_info.restype = ctypes.c_char_p
        lib.qk_load_weights.argtypes = [ctypes.c_void_p, ctypes.c_long]
        lib.qk_load_weights.restype = ctypes.c_int
        lib.qk_decode.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        lib.qk_decode.restype = ctypes.c_int
        self._lib = lib
        fields = (ctypes.c_int * 16)()
        n = lib.qk_dims(fields, 16)
        f = list(fields[:n])
        if f[0] != ABI_VERSION:
            raise FpgaError(f"{self.library} speaks bridge ABI {f[0]}, this package speaks {ABI_VERSION}; rebuild it")
        self.dims = KernelDims(*f[1:6])
        self.compiled = {"number_type": "fixed" if f[6] else "float", "width": f[7], "int_bits": f[8], "par": f[9]}
        self.build_info = lib.qk_build_info().decode()
        self._weights: np.ndarray | None = None

    def load_weights(self, flat: np.ndarray) -> None:
        flat = np.ascontiguousarray(flat, dtype=np.float32)
        if flat.size != self._lib.qk_weight_words():
            raise FpgaError(f"weight buffer has {flat.size} words, the library was built for "
                            f"{self._lib.qk_weight_words()}")
        self._weights = flat
        with _LIB_LOCK:
            self._load_locked()

    def _load_locked(self):
        if self._lib.qk_load_weights(self._weights.ctypes.data, self._weights.size) != 0:
            raise FpgaError("the C-simulation refused the weight buffer")
        _LIB_OWNERS[str(self.library)] = id(self)

    def decode(self, h: np.ndarray) -> np.ndarray:
        if self._weights is None:
            raise FpgaError("decode() before load_weights()")
        h = np.ascontiguousarray(h, dtype=np.float32)
        if h.ndim != 3 or h.shape[1:] != (self.dims.seq_len, self.dims.d_model):
            raise FpgaError(f"tokens must be [B, {self.dims.seq_len}, {self.dims.d_model}], got {list(h.shape)}")
        out = np.empty_like(h)
        with _LIB_LOCK:
            if _LIB_OWNERS.get(str(self.library)) != id(self):
                self._load_locked()
            rc = self._lib.qk_decode(h.ctypes.data, out.ctypes.data, h.shape[0])
        if rc != 0:
            raise FpgaError(f"qk_decode returned {rc}")
        return out

    def info(self) -> dict:
        return {**super().info(), **self.compiled, "library": str(self.library), "build_info": self.build_info,
                "build_or_cache_s": round(self.build_s, 3), "simulation": True}

    def close(self) -> None:
        with _LIB_LOCK:
            if _LIB_OWNERS.get(str(self.library)) == id(self):
                del _LIB_OWNERS[str(self.library)]
        self._lib = None


# Register map of the s_axilite 'control' bundle as Vitis HLS lays it out for
# quattro_decoder(tokens_in, tokens_out, weights, mode): the block-level
# control word at 0x00 (bit 0 ap_start, bit 1 ap_done, bit 2 ap_idle,
# bit 3 ap_ready), GIE/IER/ISR at 0x04/0x08/0x0c, then one 64-bit address per
# m_axi pointer (low word, high word, a reserved word) and the scalar. These
# are the offsets Vitis HLS 2022-2024 generates for this argument list; the
# authoritative values are in the generated IP's
# solution/impl/ip/drivers/quattro_decoder_v1_0/src/xquattro_decoder_hw.h.
# PYNQ reads them from the .hwh when it can (ip.register_map), and the
# `register_offsets` option overrides them.
DEFAULT_REGISTERS = {"control": 0x00, "tokens_in": 0x10, "tokens_out": 0x1C, "weights": 0x28, "mode": 0x34}
AP_START, AP_DONE, AP_IDLE = 0x1, 0x2, 0x4


class _WordFormat:
    """How the board's number type packs into memory words."""

    def __init__(self, number_type: str, width: int | None, int_bits: int | None):
        self.fixed = number_type == "fixed"
        self.width, self.int_bits = (int(width), int(int_bits)) if self.fixed else (32, 0)
        self.dtype = fixed_container(self.width) if self.fixed else np.dtype("<f4")

    def pack(self, values: np.ndarray) -> np.ndarray:
        return to_fixed(values, self.width, self.int_bits) if self.fixed else np.asarray(values, "<f4")

    def unpack(self, words: np.ndarray) -> np.ndarray:
        if self.fixed:
            return from_fixed(words, self.width, self.int_bits).astype(np.float32)
        return np.asarray(words, dtype=np.float32)


class PynqTransport(Transport):
    """The synthesised IP on a PYNQ board (Zynq, Kria): Overlay + MMIO control.

    Options: ``bitstream`` (the .bit; its .hwh must sit beside it), ``ip_name``
    (default ``quattro_decoder_0``), ``number_type``/``fixed_width``/
    ``fixed_int_bits`` (what the IP was synthesised with), ``timeout_s``,
    ``register_offsets``.
    """

    name = "pynq"

    def __init__(self, dims: KernelDims, bitstream=None, ip_name: str = "quattro_decoder_0",
                 number_type: str = "float", width=None, int_bits=None, timeout_s: float = 1.0,
                 register_offsets: dict | None = None):
        if importlib.util.find_spec("pynq") is None:
            raise FpgaError("fpga_transport 'pynq' needs the PYNQ package, which is not installed "
                            "(it ships with PYNQ board images; pip install pynq on the board)")
        if not bitstream:
            raise FpgaError("fpga_transport 'pynq' needs the 'bitstream' option: the path of the .bit file "
                            "built from hls/ (with its .hwh beside it)")
        bit = Path(bitstream)
        if not bit.is_file():
            raise FpgaError(f"fpga_transport 'pynq': bitstream {bit} does not exist")
        import pynq

        self.dims = dims
        self.fmt = _WordFormat(number_type, width, int_bits)
        self.timeout_s = float(timeout_s)
        try:
            self.overlay = pynq.Overlay(str(bit))
        except Exception as exc:  # no device, wrong board, missing .hwh
            raise FpgaError(f"PYNQ could not load {bit}: {exc}") from exc
        if not hasattr(self.overlay, ip_name):
            raise FpgaError(f"{bit} has no IP named {ip_name!r}; it has {sorted(self.overlay.ip_dict)}")
        self.ip = getattr(self.overlay, ip_name)
        self.regs = dict(DEFAULT_REGISTERS)
        self.regs.update(self._offsets_from_hwh())
        self.regs.update(register_offsets or {})
        self.tokens_in = pynq.allocate(shape=(dims.token_words,), dtype=self.fmt.dtype)
        self.tokens_out = pynq.allocate(shape=(dims.token_words,), dtype=self.fmt.dtype)
        self.weights = None

    def _offsets_from_hwh(self) -> dict:
        found = {}
        rm = getattr(self.ip, "register_map", None)
        for arg in ("tokens_in", "tokens_out", "weights", "mode"):
            for reg in (f"{arg}_1", arg):  # 64-bit pointers are split into <arg>_1 / <arg>_2
                r = getattr(rm, reg, None) if rm is not None else None
                if r is not None and hasattr(r, "address"):
                    found[arg] = int(r.address)
                    break
        return found

    def _write_addr(self, reg: str, buf) -> None:
        addr = int(buf.device_address)
        self.ip.write(self.regs[reg], addr & 0xFFFFFFFF)
        self.ip.write(self.regs[reg] + 4, addr >> 32)

    def _run(self, mode: int) -> None:
        self.ip.write(self.regs["mode"], mode)
        self.ip.write(self.regs["control"], AP_START)
        deadline = time.perf_counter() + self.timeout_s
        while not (self.ip.read(self.regs["control"]) & AP_DONE):
            if time.perf_counter() > deadline:
                raise FpgaError(f"the FPGA kernel did not signal ap_done within {self.timeout_s} s")

    def load_weights(self, flat: np.ndarray) -> None:
        import pynq

        words = self.fmt.pack(flat)
        self.weights = pynq.allocate(shape=words.shape, dtype=self.fmt.dtype)
        self.weights[:] = words
        self.weights.flush()
        self._write_addr("weights", self.weights)
        self._write_addr("tokens_in", self.tokens_in)
        self._write_addr("tokens_out", self.tokens_out)
        self._run(1)

    def decode(self, h: np.ndarray) -> np.ndarray:
        h = np.asarray(h, dtype=np.float32)
        out = np.empty_like(h)
        for b in range(h.shape[0]):
            self.tokens_in[:] = self.fmt.pack(h[b].reshape(-1))
            self.tokens_in.flush()
            self._run(0)
            self.tokens_out.invalidate()
            out[b] = self.fmt.unpack(np.array(self.tokens_out)).reshape(h.shape[1:])
        return out

    def info(self) -> dict:
        return {**super().info(), "registers": {k: hex(v) for k, v in self.regs.items()},
                "number_type": "fixed" if self.fmt.fixed else "float", "width": self.fmt.width}

    def close(self) -> None:
        for buf in (self.tokens_in, self.tokens_out, self.weights):
            if buf is not None:
                buf.freebuffer()


class XrtTransport(Transport):
    """The kernel as an XRT compute unit (Alveo, Versal): pyxrt device, xclbin, bo sync.

    Options: ``xclbin`` (path), ``device_index`` (default 0), ``kernel_name``
    (default ``quattro_decoder``), ``number_type``/``fixed_width``/``fixed_int_bits``.
    """

    name = "xrt"

    def __init__(self, dims: KernelDims, xclbin=None, device_index: int = 0, kernel_name: str = "quattro_decoder",
                 number_type: str = "float", width=None, int_bits=None):
        if importlib.util.find_spec("pyxrt") is None:
            raise FpgaError("fpga_transport 'xrt' needs pyxrt, which is not installed (it comes with XRT: "
                            "source /opt/xilinx/xrt/setup.sh)")
        if not xclbin:
            raise FpgaError("fpga_transport 'xrt' needs the 'xclbin' option: the path of the .xclbin built from hls/")
        path = Path(xclbin)
        if not path.is_file():
            raise FpgaError(f"fpga_transport 'xrt': xclbin {path} does not exist")
        import pyxrt

        self.dims = dims
        self.fmt = _WordFormat(number_type, width, int_bits)
        try:
            self.device = pyxrt.device(int(device_index))
        except Exception as exc:
            raise FpgaError(f"XRT found no device {device_index}: {exc}") from exc
        xb = pyxrt.xclbin(str(path))
        uuid = self.device.load_xclbin(xb)
        self.kernel = pyxrt.kernel(self.device, uuid, kernel_name)
        nbytes = dims.token_words * self.fmt.dtype.itemsize
        self.bo_in = pyxrt.bo(self.device, nbytes, pyxrt.bo.normal, self.kernel.group_id(0))
        self.bo_out = pyxrt.bo(self.device, nbytes, pyxrt.bo.normal, self.kernel.group_id(1))
        self.bo_w = None
        self._pyxrt = pyxrt

    def load_weights(self, flat: np.ndarray) -> None:
        px = self._pyxrt
        words = self.fmt.pack(flat)
        self.bo_w = px.bo(self.device, words.nbytes, px.bo.normal, self.kernel.group_id(2))
        self.bo_w.write(words.tobytes(), 0)
        self.bo_w.sync(px.xclBOSyncDirection.XCL_BO_SYNC_BO_TO_DEVICE, words.nbytes, 0)
        self.kernel(self.bo_in, self.bo_out, self.bo_w, 1).wait()

    def decode(self, h: np.ndarray) -> np.ndarray:
        px = self._pyxrt
        h = np.asarray(h, dtype=np.float32)
        out = np.empty_like(h)
        for b in range(h.shape[0]):
            words = self.fmt.pack(h[b].reshape(-1))
            self.bo_in.write(words.tobytes(), 0)
            self.bo_in.sync(px.xclBOSyncDirection.XCL_BO_SYNC_BO_TO_DEVICE, words.nbytes, 0)
            self.kernel(self.bo_in, self.bo_out, self.bo_w, 0).wait()
            self.bo_out.sync(px.xclBOSyncDirection.XCL_BO_SYNC_BO_FROM_DEVICE, words.nbytes, 0)
            raw = np.frombuffer(bytes(self.bo_out.read(words.nbytes, 0)), dtype=self.fmt.dtype)
            out[b] = self.fmt.unpack(raw).reshape(h.shape[1:])
        return out


class EmulatedTransport(Transport):
    """The ap_fixed C simulation's arithmetic re-done in numpy/numba, bit for bit (an EMULATION).

    For long closed-loop sweeps only: ``fpga_emulation`` says what it
    reproduces and test/fpga/test_emulation.py checks it against the C
    simulation. Fixed point only (the float kernel is fast enough as cosim).
    """

    name = "emulate"

    def __init__(self, dims: KernelDims, number_type: str = "fixed", width: int | None = None,
                 int_bits: int | None = None, **_ignored):
        from quattro_ros.inference.fpga_emulation import FixedPointEmulator

        if number_type != "fixed":
            raise FpgaError("the 'emulate' fpga_transport emulates the ap_fixed kernel only; "
                            "use number_type='fixed' (or the 'cosim' transport for float)")
        self.dims = dims
        self.width, self.int_bits = int(width), int(int_bits)
        self.emulator = FixedPointEmulator(dims, self.width, self.int_bits)
        self.compiled = {"number_type": "fixed", "width": self.width, "int_bits": self.int_bits, "par": None}

    def load_weights(self, flat: np.ndarray) -> None:
        flat = np.ascontiguousarray(flat, dtype=np.float32)
        if flat.size != self.dims.weight_words:
            raise FpgaError(f"weight buffer has {flat.size} words, the kernel needs {self.dims.weight_words}")
        self.emulator.load_weights(flat)

    def decode(self, h: np.ndarray) -> np.ndarray:
        h = np.ascontiguousarray(h, dtype=np.float32)
        if h.ndim != 3 or h.shape[1:] != (self.dims.seq_len, self.dims.d_model):
            raise FpgaError(f"tokens must be [B, {self.dims.seq_len}, {self.dims.d_model}], got {list(h.shape)}")
        return self.emulator.decode(h)

    def info(self) -> dict:
        return {**super().info(), **self.compiled, "emulation": True, "matmul_paths": dict(self.emulator.paths)}


TRANSPORTS = {"cosim": CosimTransport, "pynq": PynqTransport, "xrt": XrtTransport, "emulate": EmulatedTransport}
