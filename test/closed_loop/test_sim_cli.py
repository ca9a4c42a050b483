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
    (["--system", "cartpole", "--derivatives", "mujoco", "--threads", "0"], "'threads' = 0 is out of range [1, 64]"),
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


def test_sim_takes_the_nodes_parameters_as_the_nodes_do(tmp_path):
    """--params-file and -p: mpc_node's and blender_node's tables, their checks, and the precedence
    params file < -p < flag; the MuJoCo overlay's solver settings reach the MPC."""
    import argparse

    from quattro_ros.paths import data_dir
    from quattro_ros.tools import sim

    config = data_dir("config")

    def options(*argv):
        parser = argparse.ArgumentParser()
        sim.configure(parser)
        args = parser.parse_args(list(argv))
        mpc, blender, _system, given = sim.node_settings(args)
        return sim.policy_options(mpc, blender, fpga=False), given

    opts, given = options("--params-file", str(config / "cartpole.yaml"),
                          "--params-file", str(config / "cartpole_mujoco.yaml"), "-p", "max_iterations:=4",
                          "-p", "blender_node:eps_high:=2.0")
    assert opts["derivatives"] == "mujoco" and opts["recycle_every"] == 1 and opts["tf_confirm"] is True
    assert opts["max_iterations"] == 4 and opts["eps_low"] == 0.05 and opts["eps_high"] == 2.0
    assert given["solver"] == "ilqr"                            # the overlay's: the default controller
    assert options("-p", "max_iterations:=4", "--max-iterations", "6")[0]["max_iterations"] == 6
    assert options()[0]["recycle_every"] == 0 and options()[1] == {}

    r = quattro("sim", "--system", "cartpole", "--params-file", str(config / "cartpole_mujoco.yaml"),
                "--duration", "1", "--json")
    assert r.returncode in (0, 1), r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out["controller"] == "ilqr" and out["derivatives"] == "mujoco"
    assert out["mpc_parameters"]["recycle_every"] == 1


@pytest.mark.parametrize("args,needle", [
    (["-p", "solver:=ILQR"], "'solver' = 'ILQR' is not one of"),
    (["-p", "recycle_evry:=1"], "no node declares parameter 'recycle_evry'"),
    (["-p", "system:=quadrotor"], "the system is --system"),
    (["--eps-low", "2", "--eps-high", "1"], "need 0 <= eps_low < eps_high"),
])
def test_sim_refuses_what_the_nodes_refuse(args, needle):
    r = quattro("sim", "--system", "cartpole", *args)
    assert r.returncode == 2 and needle in r.stderr, r.stderr[-2000:]
