"""iLQR's forward pass without Python per step: ``sim_bridge/mj_rollout.c``, built at first use.

``MujocoModel.rollout_feedback`` (u_t = clip(Ubar_t + alpha k_t + K_t (x_t - Xbar_t)),
x_{t+1} = mj_step, x in our state coordinates) was a Python loop around ``mj_step`` and the state
map, 75-80 % of every solve with MuJoCo derivatives. Here the whole closed loop - the feedback law,
``mj_step``, the state map at every step (the feedback law needs x_t in our coordinates, so the map
cannot move after the loop) - runs in a small C file compiled against the installed ``mujoco``
wheel's headers (``<mujoco>/include/mujoco``) and library (``<mujoco>/libmujoco.so.<version>``),
one ctypes call per line-search chunk of step sizes, on buffers whose pointers are computed once.

Why this design (quadrotor, 50-step RK4 rollouts; one-off scripts timing the candidates side by
side in one process on the shared 2-core AMD EPYC, load 4-8; the end-to-end solve times are in
BENCHMARKS.md, "Rollouts without Python per step"):

- What the Python loop cost was mostly not Python: the bindings install a default ``mjcb_time``
  (MuJoCo's profiling timers, two calls per stage of every ``mj_forward``), and that made one
  ``mj_step`` 29-34 us against 5.4-13.6 us without it, with the same states to the bit. So every
  rollout here, and the linearization's ``mujoco.rollout``, runs with the timers paused
  (``paused_timers``); the timers never touch the physics.
- (a) this C loop: a 50-step rollout costs MuJoCo's own stepping (``mj_step(m, d, 50)``) plus
  about 10 % (~16 us per call on a loaded machine: the copies in and out, the start state's map,
  ctypes); the map and the feedback law per step are lost in the noise. The build takes
  0.5-0.7 s once per MuJoCo version and compiler; loading it from the cache, milliseconds.
- (b) numba calling ``mj_step`` through ctypes function pointers (prototyped: numpy views of one
  ``mjData``'s qpos/qvel/ctrl, the existing numba state map): as fast per step as (a) and
  bit-identical, but numba cannot cache a function that holds ctypes pointers ("Cannot cache ...
  dynamic globals"), so every process would pay 6-7 s of compilation at its first rollout.
- (c) ``mujoco.rollout``: open loop only (a control sequence fixed in advance), no feedback on the
  state it produces, so it cannot run this pass; ``mujoco.batch`` steps many simulations per call
  but leaves the control between steps to Python (one call per time step, the overhead removed
  here; measured ``Batch.step`` per simulation no faster than ``mj_step`` from Python).
- Rolling out the line search's step sizes together: 94 % of the quadrotor's line searches take
  the first step size (1428 of 1521 in 3 starts x 10 s), so serially extra candidates are mostly
  wasted work; and two per call on two threads (a thread started per call, one ``mjData`` each)
  made the quadrotor's solves 2.9x slower in lockstep on this loaded machine (``bench.rollouts
  --starts 6 --configs after batch2``: total 9.2 s -> 26.6 s; the second thread waits for a
  core). ``rollout_feedback_many`` does it, bit for bit the same rollouts, and
  ``control.ilqr.forward_pass`` uses it where a model's ``rollout_batch`` > 1 (``MujocoModel``
  sets 1; raise it on a machine with idle cores).

The ``mjModel``/``mjData`` layout changes between MuJoCo versions, so nothing binary ships: the
library is built from the source with the system C compiler (``$CC``, ``cc``, ``gcc`` or
``clang``), cached under ``$QUATTRO_MJ_ROLLOUT_CACHE`` (default ``~/.cache/quattro_ros/mj_rollout``)
by MuJoCo's version and a hash of the source, MuJoCo's header, the flags and the compiler, and
refused at load unless its header version equals the loaded library's. Without a compiler (or
when the build fails) ``MujocoModel`` keeps its Python loop (timers paused all the same) and
warns once.

Same results as the Python loop: the C code performs the same IEEE operations in the same order
(``-ffp-contract=off``, no fast math), calls the same libm functions (``atan2``, ``hypot``,
``fmod``, ``sqrt``) as numba's ``quat_to_rpy_scalar`` and the same MuJoCo functions as the maps;
``test/sim/test_compiled_rollout.py`` compares every step of every state map (equal to the bit).
Every rollout starts from ``mj_resetData`` and the start state (so does the Python loop now), so
its result depends on its inputs only: bit-identical across calls, ``mjData`` copies and threads.
"""
from __future__ import annotations

import contextlib
import ctypes
import hashlib
import logging
import os
import shutil
import threading
import warnings
from pathlib import Path

import mujoco
import numpy as np

from quattro_ros import shared_library

log = logging.getLogger("quattro")

CACHE_ENV = "QUATTRO_MJ_ROLLOUT_CACHE"   # where built libraries go (default ~/.cache/quattro_ros/mj_rollout)
CC_ENV = "CC"
SOURCE = Path(__file__).with_name("mj_rollout.c")
ABI = 2                                   # QR_ABI in mj_rollout.c: qr_args' field list
FLAGS = ("-O2", "-fPIC", "-shared", "-std=c11", "-ffp-contract=off", "-fno-fast-math", "-pthread",
         "-fvisibility=default", "-Wall")
KIND_PERM, KIND_QUAD, KIND_CHART = 0, 1, 2

_lock = threading.Lock()
_lib = None          # the loaded library, or False once it could not be had
_why_not = ""        # why not, for the one warning
_timer_lock = threading.Lock()
_timer = {"cell": None, "depth": 0, "saved": None}


class BuildError(RuntimeError):
    pass


def mujoco_dir() -> Path:
    return Path(os.path.dirname(mujoco.__file__))


def mujoco_library() -> Path:
    """The ``libmujoco.so.<version>`` the wheel ships (the one the bindings have loaded)."""
    d = mujoco_dir()
    exact = d / f"libmujoco.so.{mujoco.__version__}"
    if exact.is_file():
        return exact
    cands = sorted(d.glob("libmujoco.so*"))
    if not cands:
        raise BuildError(f"no libmujoco.so* in {d}")
    return cands[0]


def find_compiler() -> str:
    cc = os.environ.get(CC_ENV) or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not cc or not (shutil.which(cc) or Path(cc).is_file()):
        raise BuildError(f"no C compiler (looked for ${CC_ENV}, cc, gcc, clang)")
    return cc


def cache_root() -> Path:
    return shared_library.cache_root(CACHE_ENV, "mj_rollout")


def build(cache_dir=None) -> Path:
    """Compile ``mj_rollout.c`` against the installed MuJoCo into a cached shared library; its path.

    The cache key hashes the source, the flags, MuJoCo's version and header, the compiler and its
    version. Concurrent builders are safe: each compiles into a private file and renames it.
    """
    include = mujoco_dir() / "include"
    header = include / "mujoco" / "mujoco.h"
    if not header.is_file():
        raise BuildError(f"the mujoco wheel has no headers ({header} is missing)")
    libmj = mujoco_library()
    cc = find_compiler()
    version = shared_library.compiler_version(cc, "C compiler", BuildError)
    h = hashlib.sha256()
    for part in (SOURCE.read_bytes(), header.read_bytes(), " ".join(FLAGS).encode(), cc.encode(), version.encode(),
                 str(libmj).encode(), mujoco.__version__.encode()):
        h.update(part)
        h.update(b"\0")
    out_dir = Path(cache_dir) if cache_dir else cache_root()
    out_dir = out_dir / f"mujoco{mujoco.__version__}_{h.hexdigest()[:16]}"
    lib = out_dir / "libquattro_mj_rollout.so"
    if lib.is_file():
        return lib
    return shared_library.compile_into(
        lib, lambda out: [cc, *FLAGS, f"-I{include}", str(SOURCE), "-o", out, f"-L{libmj.parent}",
                          f"-l:{libmj.name}", f"-Wl,-rpath,{libmj.parent}", "-lm"],
        SOURCE.name, BuildError, timeout=300)


def _load(path: Path):
    lib = ctypes.CDLL(str(path))
    lib.qr_abi.restype = ctypes.c_int
    if lib.qr_abi() != ABI:
        raise BuildError(f"{path}: ABI {lib.qr_abi()}, expected {ABI}")
    header, library = lib.qr_header_version(), lib.qr_library_version()
    if header != library:
        raise BuildError(f"{path} was built against MuJoCo headers {header}, the loaded library is {library}")
    f = lib.qr_rollout
    f.restype = ctypes.c_int
    f.argtypes = [ctypes.c_void_p]
    return lib


def library():
    """The loaded rollout library, or None (after one warning) when it cannot be built or loaded."""
    global _lib, _why_not
    if _lib is None:
        with _lock:
            if _lib is None:
                try:
                    _lib = _load(build())
                except (BuildError, OSError, AttributeError) as exc:   # AttributeError: a symbol missing
                    _lib, _why_not = False, str(exc)
                    msg = (f"compiled MuJoCo rollouts unavailable, the forward pass runs its Python loop "
                           f"(several times slower): {exc}")
                    log.warning(msg)
                    warnings.warn(msg, RuntimeWarning, stacklevel=3)
    return _lib or None


def unavailable_reason() -> str:
    return _why_not


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


def _timer_cell():
    """MuJoCo's global ``mjcb_time`` as a ctypes cell (falsy while it is NULL: compare with False), or
    False where it cannot be reached."""
    if _timer["cell"] is None:
        try:
            _timer["cell"] = ctypes.c_void_p.in_dll(ctypes.CDLL(str(mujoco_library())), "mjcb_time")
        except (BuildError, OSError, ValueError):
            _timer["cell"] = False
    return _timer["cell"]


class paused_timers:
    """``with paused_timers(): ...`` runs MuJoCo with its profiling timers off (module docstring).

    MuJoCo calls ``mjcb_time`` twice per stage of every ``mj_forward`` when it is set, and the
    Python bindings set it (a default timer, installed again with every new ``MjData``); on the
    quadrotor that was most of ``mj_step``'s time. The timers fill ``mjData.timer`` only, never the
    physics. The callback is one global of the process: while a pause lasts MuJoCo records no timers
    in any thread. Nested and concurrent pauses share one (a count under a lock): the callback set
    before the first comes back after the last, unless another was installed meanwhile.
    """

    __slots__ = ()

    def __enter__(self):
        cell = _timer_cell()
        if cell is not False:
            with _timer_lock:
                if _timer["depth"] == 0:
                    _timer["saved"] = cell.value
                    cell.value = None
                _timer["depth"] += 1
        return self

    def __exit__(self, *exc):
        cell = _timer_cell()
        if cell is not False:
            with _timer_lock:
                _timer["depth"] -= 1
                if _timer["depth"] == 0:
                    if cell.value is None:
                        cell.value = _timer["saved"]
                    _timer["saved"] = None
        return False


_P, _I = ctypes.c_void_p, ctypes.c_int


class _Args(ctypes.Structure):
    """``qr_args`` of ``mj_rollout.c``, field for field."""

    _fields_ = [("m", _P), ("datas", _P), ("nthread", _I), ("kind", _I), ("n", _I), ("nu", _I), ("T", _I),
                ("nalpha", _I), ("closed", _I), ("perm", _P), ("origin", _P), ("qpos0", _P), ("qvel0", _P),
                ("Xbar", _P), ("Ubar", _P), ("k", _P), ("K", _P), ("umin", _P), ("umax", _P), ("alphas", _P),
                ("X", _P), ("U", _P)]


class _Buffers:
    """The arrays of calls with horizon ``T`` and ``A`` step sizes, and their ``qr_args``: the inputs are
    copied in and the outputs copied out, so that a call computes no pointer (numpy's ``ctypes.data``
    costs microseconds per array)."""

    def __init__(self, owner: "CompiledRollout", T: int, A: int):
        n, nu = owner.n, owner.nu
        self.Xbar, self.Ubar = np.zeros((T + 1, n)), np.zeros((T, nu))
        self.k, self.K = np.zeros((T, nu)), np.zeros((T, nu, n))
        self.umin, self.umax, self.alphas = np.zeros(nu), np.zeros(nu), np.zeros(A)
        self.X, self.U = np.zeros((A, T + 1, n)), np.zeros((A, T, nu))
        ptr = _ptr
        self.args = _Args(owner._mptr, owner._dptr, 1, owner.kind, n, nu, T, A, 1, ptr(owner._perm),
                          ptr(owner._origin), ptr(owner._qpos0), ptr(owner._qvel0), ptr(self.Xbar),
                          ptr(self.Ubar), ptr(self.k), ptr(self.K), ptr(self.umin), ptr(self.umax),
                          ptr(self.alphas), ptr(self.X), ptr(self.U))
        self.ref = ctypes.byref(self.args)


class CompiledRollout:
    """The compiled forward pass for one ``MujocoModel`` (its ``mjModel``, state map and ``mjData``s).

    ``kind``: which of ``mj_rollout.c``'s maps the state map is; ``for_model`` picks it or answers None.
    Not for concurrent calls on one instance (nor is the model's own ``mjData``).
    """

    def __init__(self, lib, model: mujoco.MjModel, smap, kind: int, datas, perm=None, origin=None,
                 pause_timers: bool = True):
        self._fn = lib.qr_rollout
        self._pause = paused_timers if pause_timers else contextlib.nullcontext
        self.model, self.map, self.kind = model, smap, kind
        self.n, self.nu = int(smap.n), int(model.nu)
        self._datas = list(datas)
        self._dptrs = (ctypes.c_void_p * len(self._datas))(*[d._address for d in self._datas])
        self._dptr = ctypes.addressof(self._dptrs)
        self._perm = np.ascontiguousarray(perm if perm is not None else np.zeros(1), dtype=np.int32)
        self._origin = np.ascontiguousarray(origin if origin is not None else np.zeros(1), dtype=np.float64)
        self._qpos0, self._qvel0 = np.zeros(model.nq), np.zeros(model.nv)
        self._mptr = model._address
        self._bufs: dict = {}

    @property
    def nthread(self) -> int:
        return len(self._datas)

    def _buffers(self, T: int, A: int) -> _Buffers:
        buf = self._bufs.get((T, A))
        if buf is None:
            if len(self._bufs) >= 8:   # a few shapes: the horizon, an iLQR-TF prompt, the batch sizes
                self._bufs.pop(next(iter(self._bufs)))
            buf = self._bufs[(T, A)] = _Buffers(self, T, A)
        return buf

    def _run(self, buf: _Buffers, closed: int, nthread: int):
        self.map.to_mj(buf.Xbar[0], self._qpos0, self._qvel0)
        buf.args.closed, buf.args.nthread = closed, nthread
        with self._pause():
            self._fn(buf.ref)

    def feedback(self, Xbar, Ubar, k, K, alphas, u_min, u_max, nthread: int = 1):
        """Rollouts for each of ``alphas [A]`` -> ``X [A, T+1, n]``, ``U [A, T, m]`` (new arrays)."""
        Ubar = np.asarray(Ubar)
        T, A = Ubar.shape[0], len(alphas)
        buf = self._buffers(T, A)
        try:
            np.copyto(buf.Xbar, Xbar[:T + 1])
            np.copyto(buf.Ubar, Ubar)
            np.copyto(buf.k, k)
            np.copyto(buf.K, K)
            np.copyto(buf.umin, u_min)
            np.copyto(buf.umax, u_max)
            np.copyto(buf.alphas, alphas)
        except ValueError as exc:
            raise ValueError(f"rollout shapes: Xbar {np.shape(Xbar)}, Ubar {Ubar.shape}, k {np.shape(k)}, "
                             f"K {np.shape(K)}, alphas {np.shape(alphas)} for n={self.n}, m={self.nu}: {exc}") from None
        self._run(buf, 1, max(1, min(nthread, self.nthread)))
        return buf.X.copy(), buf.U.copy()

    def open_loop(self, x0, U):
        """``x0 [n]``, ``U [T, m]`` -> ``X [T+1, n]`` (MuJoCo clamps ``U`` to the ctrlrange, as ever)."""
        U = np.asarray(U)
        if U.ndim != 2 or U.shape[1] != self.nu:
            raise ValueError(f"U must be [T, {self.nu}], got {U.shape}")
        buf = self._buffers(U.shape[0], 1)
        np.copyto(buf.Xbar[0], x0)
        np.copyto(buf.Ubar, U)
        self._run(buf, 0, 1)
        return buf.X[0].copy()


def for_model(model: mujoco.MjModel, smap, datas, pause_timers: bool = True) -> CompiledRollout | None:
    """The compiled forward pass for a model and its state map, or None (the caller's Python loop):
    no compiler, or a state map ``mj_rollout.c`` does not know. ``datas``: one ``mjData`` per thread
    that step sizes rolled out together may use."""
    from .chart import ChartMap
    from .state_maps import CartpoleMap, QuadrotorMap

    if isinstance(smap, CartpoleMap):
        # x = [qpos0, qvel0, qpos1, qvel1] as indices into qpos ++ qvel
        kind, perm, origin = KIND_PERM, np.array([0, model.nq, 1, model.nq + 1]), None
    elif isinstance(smap, QuadrotorMap):
        kind, perm, origin = KIND_QUAD, None, None
    elif isinstance(smap, ChartMap):
        kind, perm, origin = KIND_CHART, None, smap.origin
    else:
        return None
    lib = library()
    if lib is None:
        return None
    return CompiledRollout(lib, model, smap, kind, datas, perm, origin, pause_timers)
