"""The compiled forward pass (``sim_bridge.compiled_rollout``) against the Python loop it replaces.

Every step of every state map within 1e-9 (observed: equal to the bit) - the cart-pole's
permutation, the quadrotor's Euler angles through yaw = +-pi, the chart of task robots with hinges
only and with a free joint - and bit-identical results across calls, ``mjData`` copies, threads
and batches of step sizes; the profiling timers paused without changing a state and put back after;
and the Python loop, with a warning, where no compiler builds the library.
"""
from __future__ import annotations

import importlib.util
import threading
from pathlib import Path

import mujoco
import numpy as np
import pytest
from task_fixtures import FLOATER, PENDULUM, write_task

from quattro_ros.assembly.factory import make_model, make_mpc, resolve_system
from quattro_ros.control import ilqr
from quattro_ros.systems import get_system
from sim_bridge import compiled_rollout
from sim_bridge.mujoco_model import MujocoModel
from sim_bridge.task import load_task

TOL = 1e-9
ROBOTS = Path(__file__).resolve().parents[2] / "robots"
HAS_GYM = importlib.util.find_spec("gymnasium") is not None


def _case(system, T, x0, seed=0, scale=0.05):
    """A nominal open-loop trajectory from x0 and random gains around it."""
    rng = np.random.default_rng(seed)
    span = np.where(np.isfinite(system.u_max - system.u_min), system.u_max - system.u_min, 2.0)
    Ubar = np.tile(system.u_goal, (T, 1)) + 0.1 * span * rng.standard_normal((T, system.m))
    k = 0.05 * span * rng.standard_normal((T, system.m))
    K = scale * rng.standard_normal((T, system.m, system.n))
    return x0, Ubar, k, K


def _systems(tmp_path):
    out = [("cartpole", get_system("cartpole"), None),
           ("quadrotor", get_system("quadrotor"), np.r_[0, 0, 1.0, 0.2, -0.1, 0, 0.2, -0.1, 3.0, 0.3, -0.2, 4.0])]
    out.append(("pendulum_task", load_task(write_task(tmp_path / "p", PENDULUM, {"goal": {"keyframe": "up"},
                                                                               "start": {"qpos": [0.3]}})), None))
    out.append(("floater_task", load_task(write_task(tmp_path / "f", FLOATER, {
        "goal": {"qpos": [0, 0, 1, 1, 0, 0, 0, 0]}, "start": {"qpos": [0.1, 0, 1, 0.995, 0, 0, 0.0998, 0.2],
                                                         "qvel": [0.1, 0, 0, 0.5, -0.3, 1.0, 0]}})), None))
    if HAS_GYM:
        for name in ("double_pendulum", "pusher_reach", "ant_stand"):
            out.append((name, resolve_system(str(ROBOTS / f"{name}.yaml")), None))
    return out


@pytest.fixture(scope="module")
def systems(tmp_path_factory):
    return _systems(tmp_path_factory.mktemp("robots"))


def _pair(system, **kw):
    compiled = make_model(system, "mujoco", **kw)
    python = make_model(system, "mujoco", rollouts="python", **kw)
    assert compiled.rollouts == "compiled", compiled_rollout.unavailable_reason()
    assert python.rollouts == "python"
    return compiled, python


def test_every_state_map_matches_the_python_loop_on_every_step(systems):
    for name, system, x0 in systems:
        compiled, python = _pair(system)
        T = 50 if system.name in ("cartpole", "quadrotor") else system.default_horizon
        x0, Ubar, k, K = _case(system, T, system.start if x0 is None else x0)
        Xbar_p = python.rollout(x0, Ubar)
        Xbar_c = compiled.rollout(x0, Ubar)
        assert np.max(np.abs(Xbar_c - Xbar_p)) <= TOL, name
        for alpha in (1.0, 0.5, 0.125):
            Xp, Up = python.rollout_feedback(Xbar_p, Ubar, k, K, alpha, system.u_min, system.u_max)
            Xc, Uc = compiled.rollout_feedback(Xbar_p, Ubar, k, K, alpha, system.u_min, system.u_max)
            assert Xc.shape == Xp.shape and Uc.shape == Up.shape
            assert np.max(np.abs(Xc - Xp), axis=1).max() <= TOL, (name, alpha)
            assert np.max(np.abs(Uc - Up)) <= TOL, (name, alpha)
            assert np.all(np.isfinite(Xc))
        if name == "quadrotor":
            # yaw starts at 3.0 with a yaw rate of 4 rad/s: it crosses +pi and stays unwrapped
            assert Xp[0, 8] < np.pi < Xp[-1, 8]
            assert np.max(np.abs(np.diff(Xc[:, 8]))) < 0.2
        if name == "floater_task":
            assert np.ptp(Xp[:, 3:6]) > 0.05   # the free joint's rotation moved


def test_the_quadrotor_crossing_yaw_pi_both_ways(systems):
    system = systems[1][1]
    compiled, python = _pair(system)
    for wz in (6.0, -6.0):
        x0 = np.r_[0, 0, 1.0, 0, 0, 0, 0.1, 0.05, np.sign(wz) * 3.1, 0, 0, wz]
        x0, Ubar, k, K = _case(system, 60, x0, seed=3)
        Xbar = python.rollout(x0, Ubar)
        Xp, _ = python.rollout_feedback(Xbar, Ubar, k, K, 1.0, system.u_min, system.u_max)
        Xc, _ = compiled.rollout_feedback(Xbar, Ubar, k, K, 1.0, system.u_min, system.u_max)
        assert abs(Xp[-1, 8]) > np.pi + 0.5
        assert np.max(np.abs(Xc - Xp)) <= TOL


def test_bit_identical_across_calls_batches_threads_and_data(systems):
    for name, system, x0 in systems:
        if name not in ("quadrotor", "floater_task", "pusher_reach", "ant_stand"):
            continue
        one = make_model(system, "mujoco")
        two = make_model(system, "mujoco", threads=2)
        T = 40 if name == "quadrotor" else system.default_horizon
        x0, Ubar, k, K = _case(system, T, system.start if x0 is None else x0, seed=7)
        Xbar = one.rollout(x0, Ubar)
        alphas = (1.0, 0.5, 0.25, 0.125)
        ref = [one.rollout_feedback(Xbar, Ubar, k, K, a, system.u_min, system.u_max) for a in alphas]
        for model in (one, two):
            assert model.rollout_batch == 1        # forward_pass asks for one at a time unless raised
            for _ in range(2):
                Xs, Us = model.rollout_feedback_many(Xbar, Ubar, k, K, alphas, system.u_min, system.u_max)
                assert Xs.shape == (len(alphas), T + 1, system.n)
                for (Xr, Ur), X, U in zip(ref, Xs, Us):
                    assert np.array_equal(X, Xr) and np.array_equal(U, Ur), name
        # in reverse order, and after an unrelated rollout: nothing carries over from one to the next
        one.rollout(x0 + 0.01, Ubar)
        Xs, _ = one.rollout_feedback_many(Xbar, Ubar, k, K, alphas[::-1], system.u_min, system.u_max)
        assert all(np.array_equal(X, Xr) for X, (Xr, _) in zip(Xs, ref[::-1]))
        # from two Python threads at once, each with its own model
        out = {}

        def run(tag, model):
            out[tag] = model.rollout_feedback_many(Xbar, Ubar, k, K, alphas, system.u_min, system.u_max)[0]

        threads = [threading.Thread(target=run, args=(i, m)) for i, m in enumerate((one, two))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert all(np.array_equal(out[i][j], ref[j][0]) for i in (0, 1) for j in range(len(alphas)))


def test_the_line_search_takes_the_same_step_in_batches():
    """forward_pass through rollout_feedback_many (rollout_batch 2: two step sizes per call on two threads)
    and through the Python loop one at a time: the same acceptance, step size, trajectory and best cost."""
    system = get_system("quadrotor")
    python = make_model(system, "mujoco", rollouts="python")
    T = 30
    x0, Ubar, k, K = _case(system, T, system.start, seed=5)
    X = python.rollout(x0, Ubar)
    rng = np.random.default_rng(2)
    kk = k + 0.5 * rng.normal(size=k.shape)
    for threads in (1, 2):
        model = make_model(system, "mujoco", threads=threads)
        model.rollout_batch = threads
        problem = ilqr.Problem(model, system.cost, np.tile(system.x_goal, (T + 1, 1)),
                               np.tile(system.u_goal, (T, 1)), system.u_min, system.u_max)
        J = ilqr.evaluate(problem, X, Ubar)
        trial = [ilqr.evaluate(problem, *python.rollout_feedback(X, Ubar, kk, K, a, system.u_min, system.u_max))
                 for a in (1.0, 0.5, 0.25)]
        # accepted at the first, the second or the third step size, or never
        for target in (np.inf, trial[1] + 1e-12 if trial[1] < trial[0] else trial[0] + 1e-12,
                       min(trial) + 1e-12, 0.0):
            problem.model = model
            got = ilqr.forward_pass(problem, X, Ubar, kk, K, target, (1.0, 0.5, 0.25))
            problem.model = python
            want = ilqr.forward_pass(problem, X, Ubar, kk, K, target, (1.0, 0.5, 0.25))
            assert got[0] == want[0] and got[3] == want[3] and got[4] == want[4]
            assert np.array_equal(got[1], want[1]) and np.array_equal(got[2], want[2])
        assert J > 0


def test_the_timers_are_paused_and_put_back():
    system = get_system("quadrotor")
    model = MujocoModel(system)
    timed = MujocoModel(system, mj_timers=True)
    cell = compiled_rollout._timer_cell()
    assert cell is not False, "mjcb_time not reachable"
    before = cell.value
    x0, Ubar, k, K = _case(system, 30, system.start)
    X = model.rollout(x0, Ubar)
    step = int(mujoco.mjtTimer.mjTIMER_STEP)
    d0 = model.data.timer[step].duration
    Xa, _ = model.rollout_feedback(X, Ubar, k, K, 1.0, system.u_min, system.u_max)
    model.linearize(X[:-1], Ubar)
    assert cell.value == before                          # put back
    if before:                                           # the bindings' default timer was on: it measured nothing here
        assert model.data.timer[step].duration == d0
        Xb, _ = timed.rollout_feedback(X, Ubar, k, K, 1.0, system.u_min, system.u_max)
        assert timed.data.timer[step].duration > 0
        assert np.array_equal(Xa, Xb)                     # and the timers change no state
    with compiled_rollout.paused_timers():
        with compiled_rollout.paused_timers():
            assert not cell.value
        assert not cell.value
    assert cell.value == before


def test_without_a_compiler_the_python_loop_runs_after_one_warning(monkeypatch, tmp_path):
    monkeypatch.setattr(compiled_rollout, "_lib", None)
    monkeypatch.setenv(compiled_rollout.CACHE_ENV, str(tmp_path))
    monkeypatch.setenv(compiled_rollout.CC_ENV, str(tmp_path / "no-such-cc"))
    monkeypatch.setattr(compiled_rollout.shutil, "which", lambda name: None)
    system = get_system("cartpole")
    with pytest.warns(RuntimeWarning, match="Python loop"):
        model = MujocoModel(system)
    assert model.rollouts == "python" and model.rollout_batch == 1
    assert "compiler" in compiled_rollout.unavailable_reason()
    reference = MujocoModel(system, rollouts="python")
    x0, Ubar, k, K = _case(system, 20, system.start)
    X = reference.rollout(x0, Ubar)
    Xa, _ = model.rollout_feedback(X, Ubar, k, K, 0.5, system.u_min, system.u_max)
    Xb, _ = reference.rollout_feedback(X, Ubar, k, K, 0.5, system.u_min, system.u_max)
    assert np.array_equal(Xa, Xb)
    Xs, _ = model.rollout_feedback_many(X, Ubar, k, K, (1.0, 0.5), system.u_min, system.u_max)
    assert np.array_equal(Xs[1], Xa)


def test_the_library_is_cached_by_version_and_source(tmp_path):
    a = compiled_rollout.build(cache_dir=tmp_path)
    assert a.is_file() and f"mujoco{mujoco.__version__}_" in a.parent.name
    mtime = a.stat().st_mtime_ns
    assert compiled_rollout.build(cache_dir=tmp_path) == a and a.stat().st_mtime_ns == mtime


def test_a_solve_is_the_same_either_way():
    system = get_system("quadrotor")
    results = []
    for rollouts in ("compiled", "python"):
        mpc, _ = make_mpc(system, "ilqr", "mujoco", fd_scheme="forward", recycle_every=1, recycle_steps=3,
                          rollouts=rollouts)
        x = system.start.copy()
        reports = [mpc.solve(x + 0.01 * i, 0.02 * i) for i in range(4)]
        results.append(reports)
    for a, b in zip(*results):
        assert np.array_equal(a.U, b.U) and a.iterations == b.iterations and a.cost == b.cost
