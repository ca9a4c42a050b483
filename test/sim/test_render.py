"""``quattro sim --video``: frames of the closed loop through MuJoCo's offscreen renderer, and clear errors."""
import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from PIL import Image, ImageSequence

from quattro_ros.cli import main
from sim_bridge import render


@pytest.fixture(scope="module")
def gl():
    """The GL backend a child process can open (skips only where neither EGL nor OSMesa can be initialised)."""
    try:
        return render.gl_backend()
    except render.VideoError as exc:
        pytest.skip(f"no offscreen OpenGL here: {exc}")


@pytest.fixture()
def no_run(monkeypatch):
    """A run that must not happen: the errors come before simulating."""
    import sim_bridge.closed_loop

    def refuse(*args, **kwargs):
        raise AssertionError("simulated although --video could not be met")
    monkeypatch.setattr(sim_bridge.closed_loop, "run_closed_loop", refuse)


def test_cartpole_gif_frames_follow_the_fps_and_the_pole_moves(gl, tmp_path, capsys):
    gif = tmp_path / "run.gif"
    rc = main(["sim", "--system", "cartpole", "--duration", "0.3", "--json", "--video", str(gif)])
    assert rc in (0, 1)   # 0.3 s is too short to count as settled; the run itself is not under test
    assert json.loads(capsys.readouterr().out)["video"] == str(gif)
    # 30 control instants of 10 ms (100 per second): every 4th keeps it <= 30 fps -> samples 0, 4, ..., 28.
    with Image.open(gif) as im:
        assert im.size == (480, 360)
        frames = [np.asarray(f.convert("RGB"), dtype=np.int16) for f in ImageSequence.Iterator(im)]
        assert im.info["duration"] == 40   # 25 fps: plays in simulated time
    assert len(frames) == 8
    steps = [np.abs(a - b).mean() for a, b in zip(frames, frames[1:])]
    assert min(steps) > 0 and np.abs(frames[0] - frames[-1]).mean() > 0.05, steps
    assert frames[0].std() > 1   # something drawn, not a blank frame


@pytest.mark.parametrize("name", ["run.avi", "run"])
def test_unknown_video_type_is_named_before_the_run(name, tmp_path, capsys, no_run):
    assert main(["sim", "--duration", "0.3", "--video", str(tmp_path / name)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("quattro sim: error: ") and ".gif or .mp4" in err


def test_missing_mp4_writer_says_what_to_install(monkeypatch, tmp_path, capsys, no_run):
    for module in ("imageio", "imageio.v2", "imageio_ffmpeg"):
        monkeypatch.setitem(sys.modules, module, None)   # import raises ImportError
    assert main(["sim", "--duration", "0.3", "--video", str(tmp_path / "run.mp4")]) == 2
    err = capsys.readouterr().err
    assert "pip install imageio imageio-ffmpeg" in err and ".gif" in err


def test_no_gl_backend_names_egl_and_osmesa(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(render, "_BACKEND", {})
    tried = []

    def fail(args, backend, chosen, timeout=None):
        tried.append(backend)
        return subprocess.CompletedProcess(args, render.GL_FAILED, "", f"ImportError: no lib for {backend}\n")
    monkeypatch.setattr(render, "_child", fail)
    with pytest.raises(render.VideoError, match="needs EGL or OSMesa") as info:
        render.gl_backend()
    assert tried == ["egl", "osmesa"]
    assert "MUJOCO_GL=egl (libEGL)" in str(info.value) and "no lib for osmesa" in str(info.value)


def test_frame_rate_and_strip(tmp_path):
    # quadrotor: 20 ms control -> every 2nd instant, 25 fps; a 40 Hz request keeps every instant of 25 Hz
    run = SimpleNamespace(t=np.arange(50) * 0.02, t_final=1.0)
    index, rate = render.frame_samples(run, 30)
    assert index.tolist() == list(range(0, 51, 2)) and rate == pytest.approx(25)
    assert render.frame_samples(SimpleNamespace(t=np.arange(10) * 0.04, t_final=0.4), 30)[1] == pytest.approx(25)
    frames = np.zeros((9, 20, 30, 3), np.uint8)
    frames[:, :, :, 0] = np.arange(9)[:, None, None]
    strip = render.frame_strip(frames, tmp_path / "strip.png", count=5, gap=2)
    assert strip.shape == (20, 5 * 30 + 4 * 2, 3)
    assert [int(strip[0, k * 32, 0]) for k in range(5)] == [0, 2, 4, 6, 8]
    with Image.open(tmp_path / "strip.png") as im:
        assert im.size == (158, 20)


def test_mp4_where_imageio_ffmpeg_is_installed(tmp_path):
    imageio = pytest.importorskip("imageio.v2", reason="MP4 needs imageio")
    pytest.importorskip("imageio_ffmpeg", reason="MP4 needs imageio-ffmpeg")
    frames = np.zeros((6, 36, 48, 3), np.uint8)
    frames[:, :, :, 1] = (np.arange(6) * 40)[:, None, None]
    render.write_frames(frames, tmp_path / "run.mp4", 25.0)
    with imageio.get_reader(tmp_path / "run.mp4") as reader:
        assert reader.get_meta_data()["fps"] == pytest.approx(25) and sum(1 for _ in reader) == 6
