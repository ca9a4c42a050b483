"""``quattro sim`` as a user runs it: JSON fields, plot, and clear errors for bad input."""
import json
import subprocess
import sys

import pytest


def quattro(*args, timeout=180):
    return subprocess.run([sys.executable, "-m", "quattro_ros.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_sim_json_and_plot(tmp_path):
    png = tmp_path / "run.png"
    r = quattro("sim", "--system", "cartpole", "--controller", "ilqr", "--duration", "4", "--json",
                "--plot", str(png), "--x0", "0.2,0,-0.3,0")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for key in ("final_state_error", "closed_loop_cost", "solve_ms", "iterations", "compute_s", "success"):
        assert key in out
    assert out["success"] is True and out["final_state_error"] < 0.05
    assert set(out["solve_ms"]) >= {"median", "p99"} and out["iterations"]["mean"] >= 1
    assert out["x0"] == [0.2, 0.0, -0.3, 0.0]
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize("args,needle", [
    (["--system", "cartpole", "--x0", "0,0,0"], "needs 4 values"),
    (["--system", "quadrotor", "--x0", "0,0,0,0"], "needs 12 values"),
    (["--system", "cartpole", "--x0", "0,nan,0,0"], "must be finite"),
    (["--system", "cartpole", "--x0", "a,b,c,d"], "comma-separated numbers"),
    (["--system", "cartpole", "--horizon", "1"], "horizon must be an integer >= 2"),
    (["--system", "cartpole", "--duration", "0"], "--duration must be > 0"),
    (["--system", "cartpole", "--derivatives", "mujoco", "--threads", "0"], "threads must be an integer >= 1"),
    (["--system", "cartpole", "--fd-scheme", "central"], "invalid choice: 'central'"),
])
def test_sim_bad_input_is_named(args, needle):
    r = quattro("sim", *args)
    assert r.returncode == 2
    assert needle in r.stderr
    assert "Traceback" not in r.stderr


def test_sim_forward_differences_and_threads_reach_mujoco():
    """--fd-scheme forward and --threads 2 with MuJoCo's derivatives: reported, and the pole still goes up."""
    r = quattro("sim", "--system", "cartpole", "--derivatives", "mujoco", "--fd-scheme", "forward", "--threads", "2",
                "--duration", "3", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["fd_scheme"] == "forward" and out["threads"] == 2 and out["derivatives"] == "mujoco"
    assert out["success"] is True


def test_unknown_system_and_command():
    r = quattro("sim", "--system", "boat")
    assert r.returncode == 2 and "unknown system 'boat'" in r.stderr and "task file" in r.stderr
    r = quattro("fly")
    assert r.returncode == 2 and "unknown command 'fly'" in r.stderr


def test_sim_figure8_plot_and_tracking_error(tmp_path):
    png = tmp_path / "fig8.png"
    x0 = ",".join(["0", "0", "0.5"] + ["0"] * 9)     # hover at the figure's centre
    r = quattro("sim", "--system", "quadrotor", "--controller", "ilqr", "--reference", "figure8", "--duration", "3",
                "--x0", x0, "--json", "--plot", str(png))
    out = json.loads(r.stdout)
    assert out["reference"] == "figure8" and out["plot"] == str(png)
    assert 0 < out["tracking_rms_error"] < 0.05, out["tracking_rms_error"]
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 10_000
