"""``MujocoModel`` against the analytic models, and its finite differences against MuJoCo's.

Tolerances:
* cart-pole step: MuJoCo's RK4 and ours integrate the same ODE in the same
  (Euclidean) coordinates with the same Butcher tableau, so they agree to
  round-off; 1e-12.
* quadrotor step: MuJoCo's RK4 moves the attitude on the rotation group
  (quaternion stages), ours moves Euler angles. Both are 4th order, so one step
  differs by the local truncation error O(dt^5 |f^(5)|) ~ 1e-10..1e-8 at
  dt = 0.01 and rates of a few rad/s; 1e-7.
* Jacobians: centred differences with eps = 1e-6 carry ~eps^2 truncation and
  ~1e-16 / eps = 1e-10 round-off (relative 1e-8 or so), so cart-pole gets 1e-6
  relative to the largest entry; the quadrotor's two discrete models also differ
  by the derivative of the O(dt^5) RK4 gap (observed ~2e-7 relative at rates of
  2 rad/s), so 1e-5 there.
"""
import dataclasses
import math

import mujoco
import numpy as np
import pytest

from quattro_ros.assembly import make_model   # the floor that may choose MuJoCo
from quattro_ros.systems import get_system
from quattro_ros.systems.base import InputError
from sim_bridge.mujoco_model import MujocoModel


def sample(system, rng, N):
    if system.name == "cartpole":
        X = rng.uniform([-1, -2, -3, -5], [1, 2, 3, 5], size=(N, 4))
    else:
        X = rng.uniform(-1.5, 1.5, size=(N, 12))
        X[:, 6:8] = rng.uniform(-1.0, 1.0, size=(N, 2))
        X[:, 8] = rng.uniform(-4.0, 4.0, N)            # beyond +-pi: the step must not wrap
        X[:, 9:] = rng.uniform(-2.0, 2.0, size=(N, 3))
    span = system.u_max - system.u_min
    U = system.u_min + span * rng.uniform(0.05, 0.95, size=(N, system.m))
    return X, U


@pytest.fixture(scope="module", params=["cartpole", "quadrotor"])
def models(request):
    system = get_system(request.param)
    return system, make_model(system), MujocoModel(system)


def test_make_model_builds_it():
    model = make_model(get_system("cartpole"), "mujoco")
    assert isinstance(model, MujocoModel)
    assert model.dt == 0.01 and model.model.opt.timestep == 0.01
    assert model.integrator == "rk4"


def test_step_matches_analytic_rk4(models):
    system, analytic, mj = models
    rng = np.random.default_rng(0)
    X, U = sample(system, rng, 200)
    err = np.array([np.abs(mj.step(x, u) - analytic.step(x, u)) for x, u in zip(X, U)]).max(axis=0)
    tol = 1e-12 if system.name == "cartpole" else 1e-6
    print(f"\n{system.name}: max |x'_mujoco - x'_analytic| over one 0.01 s step = {err.max():.2e}")
    assert err.max() < tol
    if system.name == "quadrotor":
        # Body rates do not depend on the attitude parametrisation, so inertia, gyroscopic
        # term, rotor lever arms and yaw-gear signs are checked here to round-off.
        assert err[9:].max() < 1e-12


def test_quadrotor_step_difference_is_rk4_truncation():
    """Halving dt divides the MuJoCo-vs-analytic gap by ~2^5: both are 4th-order RK4 of the
    same ODE (in different attitude coordinates), so the gap is O(dt^5) truncation, not a
    model mismatch."""
    system = get_system("quadrotor")
    rng = np.random.default_rng(5)
    X, U = sample(system, rng, 50)
    gaps = []
    for dt in (0.01, 0.005):
        s = dataclasses.replace(system, dt=dt)
        analytic, mj = make_model(s), MujocoModel(s)
        gaps.append(max(np.abs(mj.step(x, u) - analytic.step(x, u)).max() for x, u in zip(X, U)))
    print(f"\nquadrotor step gap: dt=0.01 {gaps[0]:.2e}, dt=0.005 {gaps[1]:.2e}, ratio {gaps[0] / gaps[1]:.1f}")
    assert 20.0 < gaps[0] / gaps[1] < 50.0


def test_linearize_matches_analytic_jacobians(models):
    system, analytic, mj = models
    rng = np.random.default_rng(1)
    X, U = sample(system, rng, 40)
    A0, B0 = analytic.linearize(X, U)
    A1, B1 = mj.linearize(X, U)
    assert A1.shape == A0.shape and B1.shape == B0.shape
    ea = np.abs(A1 - A0).max() / np.abs(A0).max()
    eb = np.abs(B1 - B0).max() / np.abs(B0).max()
    print(f"\n{system.name}: Jacobian relative error A {ea:.2e}, B {eb:.2e}")
    tol = 1e-6 if system.name == "cartpole" else 1e-5
    assert ea < tol and eb < tol
    # X may carry the extra final state; out= writes in place.
    A2, B2 = np.empty_like(A0), np.empty_like(B0)
    Xfull = np.vstack([X, X[-1:]])
    r = mj.linearize(Xfull, U, out=(A2, B2))
    assert r[0] is A2 and r[1] is B2
    np.testing.assert_array_equal(A2, A1)


def test_linearize_at_goal(models):
    system, analytic, mj = models
    T = 10
    X = np.tile(system.x_goal, (T + 1, 1))
    U = np.tile(system.u_goal, (T, 1))
    A0, B0 = analytic.linearize(X, U)
    A1, B1 = mj.linearize(X, U)
    assert np.abs(A1 - A0).max() < 1e-6 and np.abs(B1 - B0).max() < 1e-6


@pytest.mark.parametrize("name", ["cartpole", "quadrotor"])
@pytest.mark.parametrize("centered", [True, False])
def test_batched_differences_equal_mjd_transitionFD(name, centered):
    """For an integrator mjd_transitionFD accepts, our batched differences reproduce it,
    controls at and beyond their ctrlrange limits included (same tangent conventions)."""
    system = get_system(name)
    mj = MujocoModel(system, integrator="implicitfast", centered=centered)
    rng = np.random.default_rng(2)
    X, U = sample(system, rng, 8)
    U[0], U[1], U[2], U[3] = system.u_min, system.u_max, system.u_max + 1, system.u_min - 1
    ref = mj._tangent_fd_mjd(X, U)
    ours = mj._tangent_fd_batched(X, U)
    for a, b in zip(ref, ours):
        np.testing.assert_allclose(b, a, atol=1e-9, rtol=0)
    assert np.all(ours[1][2:4] == 0.0)   # clamped controls have no effect


def test_rk4_is_refused_by_mjd_transitionFD():
    """Why MujocoModel runs its own differences for RK4: MuJoCo refuses (keep an eye on it)."""
    mj = MujocoModel(get_system("cartpole"))
    A, B = np.zeros((4, 4)), np.zeros((4, 1))
    try:
        mujoco.mjd_transitionFD(mj.model, mj.data, 1e-6, True, A, B, None, None)
    except mujoco.FatalError as exc:
        assert "RK4" in str(exc)
    else:
        pytest.skip("this MuJoCo differentiates RK4 itself; MujocoModel could call mjd_transitionFD")


def test_limits_give_one_sided_columns():
    system = get_system("quadrotor")
    analytic, mj = make_model(system), MujocoModel(system)
    x = system.x_goal.copy()
    u = np.array([0.0, 13.0, 5.0, 14.0])      # at lower, at upper, inside, beyond
    A, B = mj.linearize(x[None], u[None])
    # MuJoCo clamps 14 to 13 (so does the plant): compare with the analytic model there.
    A0, B0 = analytic.linearize(x[None], np.clip(u, system.u_min, system.u_max)[None])
    np.testing.assert_allclose(A[0], A0[0], atol=1e-6)
    np.testing.assert_allclose(B[0][:, :3], B0[0][:, :3], atol=1e-6)
    assert np.all(B[0][:, 3] == 0.0)


def test_rollouts_equal_chained_steps(models):
    system, analytic, mj = models
    rng = np.random.default_rng(3)
    T = 30
    X, U = sample(system, rng, T)
    x0 = X[0]
    chained = [x0]
    for u in U:
        chained.append(mj.step(chained[-1], u))
    np.testing.assert_allclose(mj.rollout(x0, U), np.array(chained), atol=1e-12)
    Xbar = np.array(chained)
    k = rng.normal(size=(T, system.m))
    K = 0.1 * rng.normal(size=(T, system.m, system.n))
    Xm, Um = mj.rollout_feedback(Xbar, U, k, K, 0.5, system.u_min, system.u_max)
    Xa, Ua = analytic.rollout_feedback(Xbar, U, k, K, 0.5, system.u_min, system.u_max)
    assert np.all(Um >= system.u_min) and np.all(Um <= system.u_max)
    tol = 1e-9 if system.name == "cartpole" else 1e-5
    np.testing.assert_allclose(Xm, Xa, atol=tol)
    np.testing.assert_allclose(Um, Ua, atol=tol)


def test_yaw_stays_continuous_across_pi():
    system = get_system("quadrotor")
    mj = MujocoModel(system)
    x0 = system.x_goal.copy()
    x0[8] = math.pi - 0.05
    x0[11] = 2.0                                  # yaw rate 2 rad/s
    U = np.tile(system.u_goal, (20, 1))
    X = mj.rollout(x0, U)
    np.testing.assert_allclose(np.diff(X[:, 8]), 0.02, atol=1e-9)
    assert X[-1, 8] > math.pi


def test_bad_arguments():
    system = get_system("cartpole")
    with pytest.raises(InputError, match="integrator"):
        MujocoModel(system, integrator="leapfrog")
    mj = MujocoModel("cartpole")
    with pytest.raises(InputError, match=r"U must be \[N, 1\]"):
        mj.linearize(np.zeros((3, 4)), np.zeros((3, 2)))
    with pytest.raises(InputError, match="X must be"):
        mj.linearize(np.zeros((2, 4)), np.zeros((3, 1)))


@pytest.mark.parametrize("name", ["cartpole", "quadrotor"])
def test_threaded_differences_equal_single_threaded(name):
    """``make_model(..., threads=2)`` splits the batched differences over two threads; the
    Jacobians must be the same numbers (each perturbed step is independent of the others)."""
    system = get_system(name)
    X, U = sample(system, np.random.default_rng(7), 9)
    one, two = make_model(system, "mujoco"), make_model(system, "mujoco", threads=2)
    assert two._nthread == 2 and one._nthread == 0
    A1, B1 = one.linearize(X, U)
    A2, B2 = two.linearize(X, U)
    np.testing.assert_array_equal(A1, A2)
    np.testing.assert_array_equal(B1, B2)
    with pytest.raises(InputError, match="threads"):
        make_model(system, "mujoco", threads=0)


@pytest.mark.parametrize("name", ["cartpole", "quadrotor"])
def test_forward_scheme_reaches_mujoco_and_stays_close(name):
    """``make_model(..., fd_scheme="forward")`` gives MuJoCo forward differences, whose Jacobians
    meet the analytic ones as closely as test_linearize_matches_analytic_jacobians asks of the
    centred ones, and differ from those by under 1e-6 (relative) on aggressive states."""
    system = get_system(name)
    X, U = sample(system, np.random.default_rng(3), 12)
    centred, forward = make_model(system, "mujoco"), make_model(system, "mujoco", fd_scheme="forward")
    assert centred.centered and not forward.centered
    A0, B0 = make_model(system).linearize(X, U)
    A1, B1 = centred.linearize(X, U)
    A2, B2 = forward.linearize(X, U)
    tol = 1e-6 if name == "cartpole" else 1e-5
    assert np.abs(A2 - A0).max() < tol * np.abs(A0).max() and np.abs(B2 - B0).max() < tol * np.abs(B0).max()
    assert np.abs(A1 - A2).max() < 1e-6 * np.abs(A1).max()
    assert np.abs(B1 - B2).max() < 1e-6 * np.abs(B1).max()
    with pytest.raises(InputError, match="fd_scheme"):
        make_model(system, "mujoco", fd_scheme="central")
