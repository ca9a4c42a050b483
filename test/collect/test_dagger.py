"""``quattro collect --driver ilqr_tf``: iLQR-TF drives the plant, exact iLQR labels every iteration.

The labels must be the exact full backward pass at the nominal trajectory each iteration starts
from (not the prediction the controller used there), and the labelling must not change what
the controller does.
"""
import json
import subprocess
import sys

import numpy as np
import pytest

from quattro_ros.assembly.factory import make_mpc
from quattro_ros.control import ilqr
from quattro_ros.control.policies import MPCPolicy
from quattro_ros.paths import models_dir
from quattro_ros.systems import InputError, get_system
from quattro_ros.tools.collect import (DEFAULT_DRIVER, QUAD_RANGES, LoggingPolicy, make_driver, quadrotor_lhs_starts,
                                       quadrotor_ranges)

MODEL = str(models_dir() / "quadrotor_small")


def tf_driver(derivatives="analytic"):
    options = {**DEFAULT_DRIVER, "driver": "ilqr_tf", "model": MODEL, "derivatives": derivatives,
               "settings": {"tf_refresh_every": 0}}
    return make_driver(get_system("quadrotor"), options)


def closed_loop(policy, duration=0.3):
    from sim_bridge.closed_loop import run_closed_loop
    system = get_system("quadrotor")
    return run_closed_loop(system, policy, system.start, duration)


def test_labels_are_exact_backward_passes_at_the_logged_nominal():
    system = get_system("quadrotor")
    mpc = tf_driver()
    policy = LoggingPolicy(mpc, "ilqr_tf", every=2)
    closed_loop(policy)
    rows = {k: np.asarray(v) for k, v in policy.rows.items()}
    # Every iteration of every kept step is labelled, predicted ones included, and the nominal a
    # tf_confirm check stops at (no iteration: the check's backward pass agreed with the prediction).
    kept = policy.reports[::2]
    labelled = [r.iterations + r.reason.startswith("converged (predicted, confirmed") for r in kept]
    assert len(rows["X"]) == sum(labelled)
    assert sum(r.predicted_iterations for r in kept) > 0
    np.testing.assert_array_equal(np.bincount(rows["mpc_step"])[::2], labelled)
    T = mpc.settings.horizon
    worst_label, closest_prediction = 0.0, np.inf
    for i in range(0, len(rows["X"]), 3):
        X, U, ref = (rows[key][i].astype(np.float64) for key in ("X", "U", "ref"))
        problem = ilqr.Problem(mpc.model, mpc.cost, ref, np.tile(system.u_goal, (T, 1)), system.u_min, system.u_max)
        A, B = mpc.model.linearize(X[:T], U)
        k, K = np.zeros((T, system.m)), np.zeros((T, system.m, system.n))
        assert ilqr.backward(problem, A, B, X, U, 1e-7, 0, k, K)[0]
        scale = np.abs(K).max()
        worst_label = max(worst_label, np.abs(rows["K"][i] - K).max() / scale, np.abs(rows["k"][i] - k).max() / scale)
        # What the transformer predicts there, from the same exact prompt, is far from the label.
        kp, Kp = k.copy(), K.copy()
        ilqr.predict_gains(mpc.predictor, problem, X, kp, Kp, mpc.settings.prompt_len, 0.0)
        closest_prediction = min(closest_prediction, np.abs(Kp - K).max() / scale)
    assert worst_label < 1e-3
    assert closest_prediction > 1e-2


@pytest.mark.parametrize("derivatives", ["analytic", "mujoco"])
def test_labelling_leaves_the_controller_unchanged(derivatives):
    logged = LoggingPolicy(tf_driver(derivatives), "ilqr_tf", every=1)
    run_logged = closed_loop(logged)
    plain_mpc = tf_driver(derivatives)
    reports = []

    class Plain(MPCPolicy):
        def control(self, x, t):
            r = plain_mpc.solve(x, t)
            reports.append(r)
            return r.u, {}

    run_plain = closed_loop(Plain(plain_mpc))
    assert len(logged.rows["X"]) > len(run_plain.U)       # something was labelled at every step
    np.testing.assert_array_equal(run_logged.U, run_plain.U)
    np.testing.assert_array_equal(run_logged.X, run_plain.X)
    assert [r.iterations for r in logged.reports] == [r.iterations for r in reports]
    assert [r.fallbacks for r in logged.reports] == [r.fallbacks for r in reports]


def test_widened_and_pushed_starts():
    assert quadrotor_ranges() == QUAD_RANGES       # the default keeps the paper's starts
    np.testing.assert_array_equal(quadrotor_lhs_starts(20, 3, quadrotor_ranges()), quadrotor_lhs_starts(20, 3))
    ranges = quadrotor_ranges(2.0, velocity=0.5, rate=1.0)
    assert ranges["px"] == pytest.approx((-0.6, 0.6)) and ranges["pz"] == pytest.approx((0.05, 0.65))
    assert ranges["vz"] == (-0.5, 0.5) and ranges["wx"] == (-1.0, 1.0)
    starts = quadrotor_lhs_starts(200, 0, ranges)
    assert np.abs(starts[:, 0]).max() > 0.5 and np.abs(starts[:, 3:6]).max() > 0.4
    assert np.abs(starts[:, 3:6]).max() <= 0.5 and np.abs(starts[:, 9:12]).max() <= 1.0
    with pytest.raises(InputError, match="range-scale"):
        quadrotor_ranges(0.0)


def collect(tmp_path, *args):
    cmd = [sys.executable, "-m", "quattro_ros.cli", "collect", "--system", "quadrotor", "--out",
           str(tmp_path / "d.npz"), "--workers", "1", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


def test_sidecar_names_the_driver(tmp_path):
    r = collect(tmp_path, "--starts", "1", "--duration", "0.1", "--driver", "ilqr_tf", "--model", MODEL,
                "--tf-refresh-every", "0", "--range-scale", "1.5", "--velocity-range", "0.3")
    assert r.returncode == 0, r.stderr[-2000:]
    side = json.loads((tmp_path / "d.npz.json").read_text())
    assert side["driver"] == "ilqr_tf" and side["derivatives"] == "analytic"
    assert side["model"]["path"] == MODEL and len(side["model"]["weights_sha256"]) == 64
    assert side["driver_settings"] == {"tf_refresh_every": 0}
    assert side["ranges"]["vx"] == [-0.3, 0.3] and side["range_scale"] == 1.5
    data = np.load(tmp_path / "d.npz")
    assert side["samples"] == len(data["X"]) > 5


@pytest.mark.parametrize("args, message", [
    (["--model", MODEL], "--model only apply to --driver ilqr_tf"),
    (["--tf-refresh-every", "0"], "--tf-refresh-every only apply to --driver ilqr_tf"),
    (["--driver", "ilqr_tf", "--model", "/nonexistent/model"], "inference backend 'torch' unavailable"),
    (["--driver", "ilqr_tf", "--model", MODEL, "--tf-refresh-every", "-1"], "'tf_refresh_every' = -1 is out of range"),
    (["--driver", "ilqr_tf", "-p", "tf_confirm:=maybe"], "parameter 'tf_confirm' is of type bool"),
    (["-p", "horizon:=20"], "quattro collect does not use mpc_node's horizon"),
    (["-p", "tf_confirm:=true"], "tf_confirm only apply to --driver ilqr_tf"),
    (["--range-scale", "0"], "--range-scale must be > 0"),
])
def test_bad_options_say_why(tmp_path, args, message):
    r = collect(tmp_path, "--starts", "1", "--duration", "0.1", *args)
    assert r.returncode == 2 and message in r.stderr, r.stderr[-2000:]
    assert not (tmp_path / "d.npz").exists()


def test_cartpole_refuses_the_quadrotor_ranges(tmp_path):
    cmd = [sys.executable, "-m", "quattro_ros.cli", "collect", "--system", "cartpole", "--out",
           str(tmp_path / "d.npz"), "--starts", "1", "--range-scale", "2"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "are for the quadrotor" in r.stderr
