"""A closed-loop run as a video (``quattro sim --video FILE``): MuJoCo's ``mujoco.Renderer``, offscreen.

The run's states (``run.X`` at the control instants ``run.t``, then ``run.x_final``) are taken every
``stride``-th so that the video has at most ``fps`` frames per simulated second and plays in real time; each
goes through the system's state map into ``qpos``/``qvel``, ``mj_forward``, and one frame from a free
camera (``camera_plan``). GIF through Pillow, MP4 through ``imageio`` with ``imageio-ffmpeg``.

OpenGL: MuJoCo binds its GL backend from ``MUJOCO_GL`` when ``mujoco`` is first imported, and PyOpenGL its
platform from ``PYOPENGL_PLATFORM`` when ``OpenGL`` is; a process that has imported mujoco (every
``quattro sim`` has: it is the plant) cannot switch any more. So the frames are drawn in a child process
(``python -m sim_bridge.render``) started with the backend in its environment: the user's ``MUJOCO_GL``
when set, otherwise ``egl`` then ``osmesa``, the first one that can open a context (``gl_backend`` asks a
child to open one before the run, so a machine without either fails before simulating). The parent
computes everything that needs no GL (states, camera) and hands the child a model file (MJB) and arrays;
the child writes the frames into a ``.npy`` the parent reads.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quattro_ros.systems.base import InputError

FORMATS = (".gif", ".mp4")
MP4_INSTALL = "pip install imageio imageio-ffmpeg"
CANDIDATES = ("egl", "osmesa")          # tried in this order when MUJOCO_GL is unset
LIBRARY = {"egl": "libEGL", "osmesa": "libOSMesa"}
GL_FAILED = 3                           # the child's exit status when no GL context could be opened
MAX_SIDE = 4096
ELEVATION = -20.0                       # degrees: a view from slightly above
FOLLOW_BEYOND = 5.0                     # a fixed view wider than this many close-up views: follow the robot


class VideoError(InputError):
    """A ``--video`` request that cannot be met: the file's type, a missing writer or OpenGL backend."""


@dataclass(frozen=True)
class VideoSpec:
    """What ``write_video`` makes: ``path`` (.gif or .mp4), at most ``fps`` frames per simulated second,
    ``width`` x ``height`` pixels, drawn with the GL ``backend`` (a MUJOCO_GL value)."""

    path: str
    fps: float
    width: int
    height: int
    backend: str


# ----------------------------------------------------------------------------------------------
# Checks that come before a run.

def parse_size(text) -> tuple[int, int]:
    """``"480x360"`` (or a (w, h) pair) -> ``(480, 360)``; VideoError naming the problem otherwise."""
    if isinstance(text, str):
        parts = text.lower().replace(" ", "").split("x")
        try:
            w, h = (int(p) for p in parts)
        except ValueError:
            raise VideoError(f"--video-size must be WIDTHxHEIGHT in pixels, e.g. 480x360, got {text!r}") from None
    else:
        w, h = (int(v) for v in text)
    if not (16 <= w <= MAX_SIDE and 16 <= h <= MAX_SIDE):
        raise VideoError(f"--video-size needs both sides in 16..{MAX_SIDE} pixels, got {w}x{h}")
    return w, h


def video_format(path) -> str:
    """``.gif`` or ``.mp4`` from ``path``'s suffix; VideoError for any other, or where the MP4 writer is missing."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise VideoError(f"--video {path}: unknown video type {suffix or '(no suffix)'!r}; "
                         f"name a {' or '.join(FORMATS)} file")
    if suffix == ".mp4":
        mp4_writer()
    return suffix


def mp4_writer():
    """``imageio.v2`` where imageio and its ffmpeg (imageio-ffmpeg) import; VideoError saying what to install."""
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  (the ffmpeg binary imageio's MP4 writer runs)
    except ImportError as exc:
        raise VideoError(f"writing MP4 needs imageio and imageio-ffmpeg ({exc}): {MP4_INSTALL}, "
                         f"or write a .gif instead") from None
    return imageio


def _child_env(backend: str, chosen: bool) -> dict:
    env = dict(os.environ)
    env["MUJOCO_GL"] = backend
    if chosen and backend in CANDIDATES:
        env["PYOPENGL_PLATFORM"] = backend   # ours to choose too (a parent's mujoco.egl may have set it)
    root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def _child(args, backend: str, chosen: bool, timeout=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sim_bridge.render", *args], env=_child_env(backend, chosen),
                          capture_output=True, text=True, timeout=timeout)


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else "no message"


_BACKEND: dict = {}


def gl_backend() -> str:
    """The MUJOCO_GL value to render with: the user's when set, else the first of egl, osmesa that opens a
    context (asked of a child process, once per process). VideoError naming what is missing otherwise."""
    user = os.environ.get("MUJOCO_GL", "").strip()
    key = user or None
    if key in _BACKEND:
        return _BACKEND[key]
    errors = []
    for backend in ([user] if user else CANDIDATES):
        try:
            r = _child(["--probe"], backend, chosen=not user, timeout=120)
            ok, message = r.returncode == 0, _last_line(r.stderr)
        except subprocess.TimeoutExpired:
            ok, message = False, "timed out opening a context"
        if ok:
            _BACKEND[key] = backend
            return backend
        errors.append(f"{backend}: {message}")
    if user:
        raise VideoError(f"offscreen rendering with MUJOCO_GL={user} failed: {message}; unset MUJOCO_GL to "
                         f"try egl then osmesa, or set MUJOCO_GL=egl (libEGL) or MUJOCO_GL=osmesa (libOSMesa)")
    raise VideoError("offscreen rendering needs EGL or OSMesa: set MUJOCO_GL=egl (libEGL) or MUJOCO_GL=osmesa "
                     f"(libOSMesa); neither could be initialised: {'; '.join(errors)}")


def check_video(path, fps: float = 30.0, size="480x360") -> VideoSpec:
    """Everything ``--video`` needs, checked before the run: the type, the writer, fps, size and GL."""
    video_format(path)
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise VideoError(f"--video-fps must be > 0, got {fps}")
    parent = Path(path).resolve().parent
    if not parent.is_dir():
        raise VideoError(f"--video {path}: the folder {parent} does not exist")
    w, h = parse_size(size)
    return VideoSpec(str(path), float(fps), w, h, gl_backend())


# ----------------------------------------------------------------------------------------------
# States -> qpos, qvel, camera (no GL).

def frame_samples(run, fps: float) -> tuple[np.ndarray, float]:
    """(indices into the run's samples ``[X; x_final]``, the video's frame rate): every ``stride``-th
    control instant, ``stride`` the fewest that keeps it at most ``fps`` frames per simulated second."""
    n = len(run.t)
    if n == 0:
        raise VideoError("the run has no control instant to draw (is --duration shorter than one control period?)")
    period = run.t_final / n
    stride = max(1, math.ceil(1.0 / (period * fps) - 1e-9))
    return np.arange(0, n + 1, stride), 1.0 / (stride * period)


def run_states(system, run, fps: float):
    """(a fresh MjModel, qpos [F, nq], qvel [F, nv], frame rate) of the frames of ``run``."""
    from .physics import model_and_map
    model, smap = model_and_map(system)
    index, rate = frame_samples(run, fps)
    states = np.vstack([run.X, run.x_final])[index]
    qpos, qvel = np.tile(model.qpos0, (len(index), 1)), np.zeros((len(index), model.nv))
    for x, p, v in zip(states, qpos, qvel):
        smap.to_mj(x, p, v)
    return model, qpos, qvel, rate


def root_body(model) -> int:
    """The robot's root body: the tree of the first joint (body 1 when the model has no joint)."""
    return int(model.body_rootid[model.jnt_bodyid[0]]) if model.njnt else min(1, model.nbody - 1)


def camera_plan(model, qpos, qvel) -> dict:
    """A free camera that keeps the robot in view: ``lookat [F, 3]``, ``distance``, ``azimuth``, ``elevation``.

    The robot's size is the radius around its root body's subtree centre of mass that holds its geoms (the
    world's own geoms, a rail or a floor, don't count: ``model.stat.extent`` would). Where the whole path of
    that centre fits in a view of a few robot sizes the camera stands still, looking at the middle of the
    path, so the motion shows against the scene; a longer path is followed, the camera looking at the centre.
    """
    import mujoco
    data = mujoco.MjData(model)
    root = root_body(model)
    mine = np.flatnonzero(model.body_rootid[model.geom_bodyid] == root) if root > 0 else np.arange(model.ngeom)
    com = np.empty((len(qpos), 3))
    radius = 0.0
    for k, (p, v) in enumerate(zip(qpos, qvel)):
        data.qpos[:], data.qvel[:] = p, v
        mujoco.mj_forward(model, data)
        com[k] = data.subtree_com[root]
        if len(mine):
            reach = np.linalg.norm(data.geom_xpos[mine] - com[k], axis=1) + model.geom_rbound[mine]
            radius = max(radius, float(reach.max()))
    if radius <= 0:
        radius = 0.5 * float(model.stat.extent)
    half_fov = math.radians(model.vis.global_.fovy) / 2
    tracking = 1.3 * radius / math.tan(half_fov)                 # the robot fills most of the view
    low, high = com.min(axis=0), com.max(axis=0)
    fixed = 1.25 * (0.5 * float(np.linalg.norm(high - low)) + radius) / math.tan(half_fov)
    if fixed <= FOLLOW_BEYOND * tracking:
        lookat, distance = np.repeat(((low + high) / 2)[None], len(com), axis=0), fixed
    else:
        lookat, distance = com, tracking
    return {"lookat": lookat, "distance": float(max(distance, 4 * model.vis.map.znear * model.stat.extent)),
            "azimuth": float(model.vis.global_.azimuth), "elevation": ELEVATION}


# ----------------------------------------------------------------------------------------------
# GL: in this process (it must have been started with a working MUJOCO_GL).

def fit_framebuffer(model, width: int, height: int) -> None:
    """Grow ``model``'s offscreen framebuffer to at least ``width`` x ``height`` (MJCF default 640x480)."""
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)


def render_frames(model, qpos, qvel, width: int, height: int, lookat, distance: float, azimuth: float,
                  elevation: float, out=None, renderer=None) -> np.ndarray:
    """Frames ``[F, height, width, 3]`` uint8 of the states ``qpos [F, nq]``, ``qvel [F, nv]`` seen from a
    free camera (``lookat [F, 3]``). Needs this process's ``mujoco`` imported with an offscreen MUJOCO_GL
    (or ``renderer``, a ``mujoco.Renderer`` of ``model`` at this size, which is closed at the end)."""
    import mujoco
    fit_framebuffer(model, width, height)
    data = mujoco.MjData(model)
    camera = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, camera)
    camera.distance, camera.azimuth, camera.elevation = distance, azimuth, elevation
    frames = np.empty((len(qpos), height, width, 3), np.uint8) if out is None else out
    with renderer or mujoco.Renderer(model, height, width) as renderer:
        for k in range(len(qpos)):
            data.qpos[:], data.qvel[:] = qpos[k], qvel[k]
            mujoco.mj_forward(model, data)
            camera.lookat[:] = lookat[k]
            renderer.update_scene(data, camera)
            renderer.render(out=frames[k])
    return frames


# ----------------------------------------------------------------------------------------------
# The whole: a run -> frames (in a child) -> a file.

def render_run(system, run, fps: float = 30.0, size=(480, 360), backend: str | None = None):
    """(frames ``[F, H, W, 3]`` uint8, frame rate) of ``run``, drawn in a child process with the GL
    ``backend`` (default: ``gl_backend()``). The frames are a read-only map of a file already unlinked."""
    import mujoco
    width, height = parse_size(size)
    backend = backend or gl_backend()
    model, qpos, qvel, rate = run_states(system, run, fps)
    camera = camera_plan(model, qpos, qvel)
    with tempfile.TemporaryDirectory(prefix="quattro-video-", ignore_cleanup_errors=True) as tmp:
        job = Path(tmp)
        mujoco.mj_saveModel(model, str(job / "model.mjb"), None)
        np.savez(job / "job.npz", qpos=qpos, qvel=qvel, size=np.array([width, height]), **camera)
        r = _child([str(job)], backend, chosen=not os.environ.get("MUJOCO_GL", "").strip())
        if r.returncode == GL_FAILED:
            raise VideoError(f"offscreen rendering with MUJOCO_GL={backend} failed: {_last_line(r.stderr)}")
        if r.returncode != 0:
            raise RuntimeError(f"rendering the video failed (exit {r.returncode}):\n{r.stderr.strip()}")
        frames = np.load(job / "frames.npy", mmap_mode="r")
    return frames, rate


def write_frames(frames, path, fps: float) -> None:
    """``frames [F, H, W, 3]`` uint8 to ``path``: a looping GIF (Pillow) or an H.264 MP4 (imageio-ffmpeg)."""
    suffix = video_format(path)
    if suffix == ".gif":
        from PIL import Image
        images = [Image.fromarray(np.ascontiguousarray(f)) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=1000.0 / fps, loop=0)
    else:
        imageio = mp4_writer()
        with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=2) as writer:
            for f in frames:
                writer.append_data(np.asarray(f))


def write_video(system, run, spec: VideoSpec) -> dict:
    """``run`` of ``system`` into ``spec.path``; returns ``{"frames", "fps", "backend"}``."""
    frames, rate = render_run(system, run, spec.fps, (spec.width, spec.height), spec.backend)
    write_frames(frames, spec.path, rate)
    return {"frames": int(len(frames)), "fps": float(rate), "backend": spec.backend}


def frame_strip(frames, path, count: int = 5, gap: int = 4) -> np.ndarray:
    """``count`` frames evenly spaced from first to last, side by side with ``gap`` white pixels between,
    to the PNG ``path``; returns the strip [H, W', 3]."""
    from PIL import Image
    frames = np.asarray(frames)
    if frames.ndim != 4 or len(frames) == 0:
        raise ValueError(f"frames must be [F, H, W, 3] with F >= 1, got shape {frames.shape}")
    index = np.unique(np.round(np.linspace(0, len(frames) - 1, max(1, count))).astype(int))
    h, w = frames.shape[1:3]
    strip = np.full((h, len(index) * w + (len(index) - 1) * gap, 3), 255, np.uint8)
    for k, i in enumerate(index):
        strip[:, k * (w + gap):k * (w + gap) + w] = frames[i, :, :, :3]
    Image.fromarray(strip).save(path)
    return strip


# ----------------------------------------------------------------------------------------------
# The child process: ``python -m sim_bridge.render --probe`` or ``python -m sim_bridge.render JOB``.

def _open_gl(model, width: int, height: int):
    """A ``mujoco.Renderer`` that has drawn once, or exit GL_FAILED with the reason on stderr."""
    try:
        import mujoco
        renderer = mujoco.Renderer(model, height, width)
        renderer.update_scene(mujoco.MjData(model))
        renderer.render()
        return renderer
    except Exception as exc:   # whatever the backend raises: ImportError, RuntimeError, GLError ...
        print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
        sys.exit(GL_FAILED)


def _main(argv) -> int:
    try:
        import mujoco
    except Exception as exc:   # an invalid MUJOCO_GL is an error of import
        print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
        return GL_FAILED
    if argv == ["--probe"]:
        _open_gl(mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>"), 16, 16)
        return 0
    job = Path(argv[0])
    model = mujoco.MjModel.from_binary_path(str(job / "model.mjb"))
    spec = np.load(job / "job.npz")
    width, height = (int(v) for v in spec["size"])
    fit_framebuffer(model, width, height)
    renderer = _open_gl(model, width, height)
    frames = np.lib.format.open_memmap(job / "frames.npy", mode="w+", dtype=np.uint8,
                                       shape=(len(spec["qpos"]), height, width, 3))
    render_frames(model, spec["qpos"], spec["qvel"], width, height, spec["lookat"], float(spec["distance"]),
                  float(spec["azimuth"]), float(spec["elevation"]), out=frames, renderer=renderer)
    frames.flush()
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
