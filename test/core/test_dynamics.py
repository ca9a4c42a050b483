"""Systems: analytic Jacobians of the discrete step against central differences."""
import numpy as np
import pytest

from quattro_ros.systems import FiniteDifferenceModel, InputError, get_system, make_model
from quattro_ros.systems.quadrotor import read_mjcf
from quattro_ros.paths import mjcf_path


def central_jacobians(model, x, u, h=1e-6):
    n, m = x.size, u.size
    A, B = np.empty((n, n)), np.empty((n, m))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        A[:, j] = (model.step(x + e, u) - model.step(x - e, u)) / (2 * h)
    for j in range(m):
        e = np.zeros(m)
        e[j] = h
        B[:, j] = (model.step(x, u + e) - model.step(x, u - e)) / (2 * h)
    return A, B


def random_points(system, rng, count):
    for _ in range(count):
        x = system.x_goal + rng.normal(scale=0.4, size=system.n)
        u = system.u_goal + rng.normal(scale=2.0, size=system.m)
        yield x, u


@pytest.mark.parametrize("name", ["cartpole", "quadrotor"])
@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_batched_jacobians_match_central_differences(name, integrator):
    system = get_system(name)
    model = make_model(system, integrator=integrator)
    rng = np.random.default_rng(1)
    pts = list(random_points(system, rng, 12))
    X = np.array([p[0] for p in pts])
    U = np.array([p[1] for p in pts])
    A, B = model.linearize(X, U)
    assert A.shape == (12, system.n, system.n) and B.shape == (12, system.n, system.m)
    for t in range(12):
        Ac, Bc = central_jacobians(model, X[t], U[t])
        assert np.abs(A[t] - Ac).max() <= 1e-6 * max(1.0, np.abs(Ac).max())
        assert np.abs(B[t] - Bc).max() <= 1e-6 * max(1.0, np.abs(Bc).max())


@pytest.mark.parametrize("name", ["cartpole", "quadrotor"])
def test_structural_pattern_covers_every_nonzero_and_xdot_matches_dynamics(name):
    """The RK4 chain rule only visits the pattern from ``structure``: a missed entry would be a silent error."""
    from quattro_ros.systems import integrators as ig
    from quattro_ros.systems.kernels import continuous, continuous_jacobian
    system = get_system(name)
    model = make_model(system)
    rows, cols = ig.structure(model.sid, system.n, system.m, model.p)
    pattern = np.zeros((system.n, system.n), dtype=bool)
    pattern[rows, cols] = True
    assert 0 < pattern.sum() < system.n ** 2
    for x, u in random_points(system, np.random.default_rng(2), 20):
        out, ref = np.empty(system.n), np.empty(system.n)
        fx, fu = np.zeros((system.n, system.n)), np.zeros((system.n, system.m))
        continuous_jacobian(model.sid, x, u, model.p, out, fx, fu)
        continuous(model.sid, x, u, model.p, ref)
        assert not np.any(fx[~pattern])
        np.testing.assert_allclose(out, ref, rtol=1e-14, atol=1e-14)


def test_rk4_and_euler_differ_and_rk4_is_more_accurate():
    system = get_system("cartpole")
    x, u = np.array([0.1, 0.2, 0.4, -0.3]), np.array([1.5])
    fine = make_model(system, integrator="rk4")
    fine.dt = system.dt / 100
    ref = x.copy()
    for _ in range(100):
        ref = fine.step(ref, u)
    err_rk4 = np.abs(make_model(system, integrator="rk4").step(x, u) - ref).max()
    err_euler = np.abs(make_model(system, integrator="euler").step(x, u) - ref).max()
    assert err_rk4 < 1e-3 * err_euler


def test_fd_provider_fits_the_same_interface():
    system = get_system("quadrotor")
    exact = make_model(system)
    fd = make_model(system, "fd")
    assert isinstance(fd, FiniteDifferenceModel)
    X = np.tile(system.x_goal, (5, 1)) + 0.1
    U = np.tile(system.u_goal, (5, 1))
    A, B = exact.linearize(X, U)
    Af, Bf = fd.linearize(X, U)
    assert np.abs(A - Af).max() < 1e-6 and np.abs(B - Bf).max() < 1e-6
    np.testing.assert_allclose(fd.rollout(X[0], U), exact.rollout(X[0], U))


@pytest.mark.parametrize("name", ["cartpole", "quadrotor"])
def test_forward_differences_are_close_and_take_fewer_steps(name):
    """``fd_scheme="forward"``: one step per column (plus the nominal one) instead of two, and
    Jacobians still within 1e-5 of the analytic ones (an O(eps) error instead of O(eps^2))."""
    system = get_system(name)
    exact = make_model(system)
    calls = []

    def counted(x, u):
        calls.append(1)
        return exact.step(x, u)

    X = np.tile(system.x_goal, (4, 1)) + 0.1
    U = np.tile(system.u_goal, (4, 1)) + 0.05
    A, B = exact.linearize(X, U)
    for centered, per_step in ((True, 2 * (system.n + system.m)), (False, system.n + system.m + 1)):
        calls.clear()
        Af, Bf = FiniteDifferenceModel(counted, system.n, system.m, system.dt, centered=centered).linearize(X, U)
        assert len(calls) == 4 * per_step
        assert np.abs(A - Af).max() < 1e-5 and np.abs(B - Bf).max() < 1e-5
    assert not make_model(system, "fd", fd_scheme="forward").centered
    with pytest.raises(InputError, match="fd_scheme must be one of centered, forward"):
        make_model(system, "fd", fd_scheme="backward")


def test_quadrotor_parameters_come_from_the_mjcf(tmp_path):
    body = read_mjcf()
    system = get_system("quadrotor")
    assert system.params[0] == body["mass"]                          # p = [mass, Ixx, Iyy, Izz, g, ...]
    np.testing.assert_array_equal(system.params[1:4], body["inertia"])
    # The hover input balances gravity exactly for the mass in the MJCF, not a 1 kg default.
    xdot = make_model(system).continuous(system.x_goal, system.u_goal)
    assert np.abs(xdot).max() < 1e-12
    assert body["mass"] != 1.0
    heavier = mjcf_path("quadrotor").read_text().replace('mass="1.325"', 'mass="2.0"')
    path = tmp_path / "heavy.xml"
    path.write_text(heavier)
    assert read_mjcf(path)["mass"] == 2.0
    np.testing.assert_allclose(body["rotor_xy"], [[-0.14, -0.18], [-0.14, 0.18], [0.14, 0.18], [0.14, -0.18]])
    np.testing.assert_allclose(np.abs(body["yaw_coeff"]), 0.0201)
    np.testing.assert_allclose(body["u_max"], 13.0)


def test_unknown_system_and_derivatives_are_named():
    with pytest.raises(InputError, match="unknown system 'boat'.*cartpole, quadrotor"):
        get_system("boat")
    with pytest.raises(InputError, match="unknown derivative provider 'magic'"):
        make_model(get_system("cartpole"), "magic")


@pytest.mark.parametrize("bad,match", [([0.0, 0.0, 0.0], "must have 4 elements"),
                                       ([0.0, np.nan, 0.0, 0.0], "non-finite values at indices \\[1\\]"),
                                       ([0.0, 0.0, np.inf, 0.0], "non-finite"),
                                       ("abc", "must be a vector of 4 numbers")])
def test_state_checks_name_the_problem(bad, match):
    with pytest.raises(InputError, match=match):
        get_system("cartpole").check_state(bad)
