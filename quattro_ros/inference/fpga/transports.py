"""Ways to reach the HLS decoder kernel: C simulation, PYNQ, XRT.

Every transport takes the decoder's input tokens ``h [B, L, d]`` (float32)
and returns ``decode(h)`` of the same shape, and reports the dimensions it
was built for (:class:`~quattro_ros.inference.fpga.layout.KernelDims`) so the
backend can refuse a kernel built for another checkpoint.

- :class:`CosimTransport` calls the kernel compiled with g++ into a shared
  library (``build``: once per config, number type and source version;
  cached) through ctypes. This is a *simulation* of the kernel's arithmetic, not of
  its timing.
- :class:`PynqTransport` drives the IP on a Zynq/Kria board through PYNQ.
- :class:`XrtTransport` drives it as an Alveo/Versal kernel through pyxrt.

Without the package, the image (bitstream, xclbin), the quattro_config.h it
was built from (or with one for another shape) or the device, the board
transports fail at construction with an :class:`FpgaError` that says which.
"""
from __future__ import annotations

import ctypes
import importlib.util
import threading
import time
from pathlib import Path

import numpy as np

from quattro_ros.inference.fpga.build import ABI_VERSION, build_cosim_library
from quattro_ros.inference.fpga.layout import (
    FpgaError,
    KernelDims,
    dims_from_header,
    fixed_container,
    from_fixed,
    to_fixed,
)
from quattro_ros.inference.fpga.params import EMULATE_NEEDS_FIXED

# --- the transports ---------------------------------------------------------

class Transport:
    """Interface: ``dims``, ``load_weights(flat)``, ``decode(h)``, ``info()``, ``close()``.

    Every transport is built as ``cls(dims, number_type=, width=, int_bits=,
    **own)`` where ``own`` holds only the options it names in ``options``
    (``FpgaBackend`` picks them from its keywords).
    """

    name = "abstract"
    options: tuple[str, ...] = ()
    dims: KernelDims

    def load_weights(self, flat: np.ndarray) -> None:
        raise NotImplementedError

    def decode(self, h: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def info(self) -> dict:
        return {"transport": self.name, "dims": self.dims.as_dict()}

    def close(self) -> None:
        pass


def check_dims(model_dims: KernelDims, kernel_dims: KernelDims, what: str) -> None:
    """Refuse a kernel built for another shape, naming both shapes and what differs."""
    diffs = model_dims.differences(kernel_dims)
    if diffs:
        raise FpgaError(f"{what} was built for other dimensions than the checkpoint ({'; '.join(diffs)}; "
                        f"checkpoint {model_dims.describe()} vs kernel {kernel_dims.describe()}). "
                        "Re-export with `quattro export-hls` and rebuild the kernel")


def check_image_config(dims: KernelDims, image: Path, kernel_config, transport: str) -> str:
    """The quattro_config.h a board image was built from (``kernel_config``, else beside the image),
    checked against the checkpoint's shape -> its path. A missing config is refused: without it
    nothing says which shape the image computes."""
    cfg = Path(kernel_config) if kernel_config else image.with_name("quattro_config.h")
    if not cfg.is_file():
        raise FpgaError(f"fpga_transport '{transport}': no kernel config for {image} ({cfg} does not exist). "
                        f"Give the quattro_config.h the image was built from (option kernel_config / parameter "
                        f"fpga_kernel_config); the checkpoint needs {dims.describe()}")
    check_dims(dims, dims_from_header(cfg.read_text()), f"the {transport} image {image} (config {cfg})")
    return str(cfg)


# The kernel keeps its weights in globals (its on-chip memories), so one
# loaded library holds one model's weights. Remember who loaded them last.
_LIB_OWNERS: dict[str, int] = {}
_LIB_LOCK = threading.Lock()


class CosimTransport(Transport):
    """The HLS C++ compiled natively and called through ctypes (a simulation)."""

    name = "cosim"
    options = ("par", "par_out", "cache_dir", "library")

    def __init__(self, dims: KernelDims, number_type: str = "float", width: int | None = None,
                 int_bits: int | None = None, par: int = 16, par_out: int = 1, cache_dir=None, library=None):
        self.number_type = number_type
        self.width, self.int_bits = (width, int_bits) if number_type == "fixed" else (32, 0)
        t0 = time.perf_counter()
        self.library = Path(library) if library else build_cosim_library(
            dims, number_type, width, int_bits, par, cache_dir, par_out=par_out)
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
        self.compiled = {"number_type": "fixed" if f[6] else "float", "width": f[7], "int_bits": f[8], "par": f[9],
                         "par_out": f[11]}
        self.build_info = lib.qk_build_info().decode()
        self._weights: np.ndarray | None = None
        check_dims(dims, self.dims, f"the kernel library {self.library}")
        if self.compiled["number_type"] != number_type:
            raise FpgaError(f"the kernel library {self.library} computes in {self.compiled['number_type']}, "
                            f"number_type={number_type!r} was asked for")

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

    Options: ``bitstream`` (the .bit; its .hwh must sit beside it),
    ``kernel_config`` (the quattro_config.h it was built from; default: beside
    the bitstream, required), ``ip_name`` (default ``quattro_decoder_0``),
    ``timeout_s``, ``register_offsets``; ``number_type``/``width``/``int_bits``
    are what the IP was synthesised with.
    """

    name = "pynq"
    options = ("bitstream", "ip_name", "timeout_s", "register_offsets", "kernel_config")

    def __init__(self, dims: KernelDims, number_type: str = "float", width=None, int_bits=None, bitstream=None,
                 ip_name: str = "quattro_decoder_0", timeout_s: float = 1.0, register_offsets: dict | None = None,
                 kernel_config=None):
        if importlib.util.find_spec("pynq") is None:
            raise FpgaError("fpga_transport 'pynq' needs the PYNQ package, which is not installed "
                            "(it ships with PYNQ board images; pip install pynq on the board)")
        if not bitstream:
            raise FpgaError("fpga_transport 'pynq' needs the 'bitstream' option: the path of the .bit file "
                            "built from hls/ (with its .hwh beside it)")
        bit = Path(bitstream)
        if not bit.is_file():
            raise FpgaError(f"fpga_transport 'pynq': bitstream {bit} does not exist")
        self.kernel_config = check_image_config(dims, bit, kernel_config, "pynq")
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

    Options: ``xclbin`` (path), ``kernel_config`` (as for pynq: required,
    default beside the xclbin), ``device_index`` (default 0), ``kernel_name``
    (default ``quattro_decoder``); ``number_type``/``width``/``int_bits`` are
    what the kernel was synthesised with.
    """

    name = "xrt"
    options = ("xclbin", "device_index", "kernel_name", "kernel_config")

    def __init__(self, dims: KernelDims, number_type: str = "float", width=None, int_bits=None, xclbin=None,
                 device_index: int = 0, kernel_name: str = "quattro_decoder", kernel_config=None):
        if importlib.util.find_spec("pyxrt") is None:
            raise FpgaError("fpga_transport 'xrt' needs pyxrt, which is not installed (it comes with XRT: "
                            "source /opt/xilinx/xrt/setup.sh)")
        if not xclbin:
            raise FpgaError("fpga_transport 'xrt' needs the 'xclbin' option: the path of the .xclbin built from hls/")
        path = Path(xclbin)
        if not path.is_file():
            raise FpgaError(f"fpga_transport 'xrt': xclbin {path} does not exist")
        self.kernel_config = check_image_config(dims, path, kernel_config, "xrt")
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

    For long closed-loop sweeps only: ``emulation`` says what it
    reproduces and test/fpga/test_emulation.py checks it against the C
    simulation. Fixed point only: the float kernel's C simulation is fast enough as cosim, and
    this emulation's arithmetic is ap_fixed's integers throughout.
    """

    name = "emulate"

    def __init__(self, dims: KernelDims, number_type: str = "fixed", width: int | None = None,
                 int_bits: int | None = None):
        from quattro_ros.inference.fpga.emulation import FixedPointEmulator

        if number_type != "fixed":
            raise FpgaError(f"fpga_transport 'emulate' cannot run number type {number_type!r}: {EMULATE_NEEDS_FIXED} "
                            "(FpgaBackend: number_type='fixed'); the float kernel runs on fpga_transport 'cosim'")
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
