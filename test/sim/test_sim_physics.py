"""``Physics``: reset/state round trips, command validation and clipping, hover."""
import math

import numpy as np
import pytest

from quattro_ros.systems import get_system, make_model
from quattro_ros.systems.base import InputError
from sim_bridge.physics import Physics


def random_states(name, rng, count):
    if name == "cartpole":
        # The hinge angle is not wrapped, so any real angle round-trips.
        return rng.uniform([-2, -3, -8, -10], [2, 3, 8, 10], size=(count, 4))
    X = rng.uniform(-2.0, 2.0, size=(count, 12))
    X[:, 6] = rng.uniform(-math.pi, math.pi, count)
    X[:, 7] = rng.uniform(-1.5, 1.5, count)
    X[:, 8] = rng.uniform(-math.pi, math.pi, count)
    return X


@pytest.fixture(scope="module", params=["cartpole", "quadrotor"])
def sim(request):
    return Physics(request.param)


def test_sizes_limits_and_timestep(sim):
    system = get_system(sim.system_name)
    assert (sim.n, sim.m) == (system.n, system.m)
    np.testing.assert_array_equal(sim.u_min, system.u_min)
    np.testing.assert_array_equal(sim.u_max, system.u_max)
    assert sim.timestep == {"cartpole": 0.01, "quadrotor": 0.001}[sim.system_name]
    assert Physics(sim.system_name, timestep=0.002).timestep == 0.002
    with pytest.raises(InputError, match="timestep"):
        Physics(sim.system_name, timestep=-1.0)


def test_reset_state_round_trip(sim):
    rng = np.random.default_rng(0)
    out = np.empty(sim.n)
    for x in random_states(sim.system_name, rng, 200):
        sim.reset(x)
        np.testing.assert_allclose(sim.state(), x, atol=1e-12, rtol=0)
        assert sim.state(out=out) is out
        assert sim.time == 0.0
        assert np.all(sim.data.ctrl == 0.0)


def test_quadrotor_state_wraps_yaw_unless_given_a_reference():
    sim = Physics("quadrotor")
    x = np.zeros(12)
    x[8] = 1.5 * math.pi
    sim.reset(x)
    assert sim.state()[8] == pytest.approx(-0.5 * math.pi)
    assert sim.state(ref=x)[8] == pytest.approx(1.5 * math.pi)


def test_reset_rejects_bad_states(sim):
    with pytest.raises(InputError, match=f"must have {sim.n} elements"):
        sim.reset(np.zeros(sim.n + 1))
    bad = np.zeros(sim.n)
    bad[1] = np.nan
    with pytest.raises(InputError, match=r"non-finite values at indices \[1\]"):
        sim.reset(bad)


def test_apply_validates_and_reports_clipping(sim):
    m = sim.m
    with pytest.raises(InputError, match=f"must have {m} elements, got shape \\({m + 1},\\)"):
        sim.apply(np.ones(m + 1))
    with pytest.raises(InputError, match=f"must have {m} elements"):
        sim.apply([])
    for bad in (np.nan, np.inf, -np.inf):
        u = np.ones(m)
        u[-1] = bad
        with pytest.raises(InputError, match=f"non-finite values at indices \\[{m - 1}\\]"):
            sim.apply(u)
    with pytest.raises(InputError, match="vector"):
        sim.apply("thrust")
    inside = 0.5 * (sim.u_min + sim.u_max) + 0.1
    assert sim.apply(inside) is False and not sim.last_clipped
    np.testing.assert_array_equal(sim.data.ctrl, inside)
    above = sim.u_max + 1.0
    assert sim.apply(above) is True and sim.last_clipped
    np.testing.assert_array_equal(sim.data.ctrl, sim.u_max)
    assert sim.apply(sim.u_min - 5.0) is True
    np.testing.assert_array_equal(sim.data.ctrl, sim.u_min)


def test_step_advances_time_and_validates(sim):
    sim.reset(np.zeros(sim.n) if sim.system_name == "cartpole" else get_system("quadrotor").x_goal)
    sim.step()
    sim.step(9)
    assert sim.time == pytest.approx(10 * sim.timestep)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(InputError, match="positive integer"):
            sim.step(bad)


def test_cartpole_matches_analytic_over_a_second():
    """MuJoCo's RK4 at 0.01 s and the analytic RK4 integrate the same ODE the same way."""
    system = get_system("cartpole")
    model = make_model(system)
    sim = Physics("cartpole")
    x = np.array([0.1, -0.2, 0.3, 0.5])
    sim.reset(x)
    for t in range(100):
        u = np.array([5.0 * math.sin(0.1 * t)])
        sim.apply(u)
        sim.step()
        x = model.step(x, u)
    np.testing.assert_allclose(sim.state(), x, atol=1e-10)


def test_quadrotor_hovers_at_u_goal():
    """Thrust u_goal = m g / 4 per rotor holds the MJCF's body still: the masses agree.

    A 1 % mass mismatch would drift 0.5 * 0.098 m/s^2 * (1 s)^2 = 5 cm, far above the bound.
    """
    system = get_system("quadrotor")
    sim = Physics("quadrotor", timestep=0.001)
    sim.reset(system.x_goal)
    assert sim.apply(system.u_goal) is False
    sim.step(1000)
    assert sim.time == pytest.approx(1.0)
    x = sim.state()
    print(f"\nquadrotor hover drift after 1 s at dt=0.001: {np.abs(x - system.x_goal).max():.2e}")
    assert np.abs(x[:3] - system.x_goal[:3]).max() < 1e-6
    assert np.abs(x - system.x_goal).max() < 1e-6
