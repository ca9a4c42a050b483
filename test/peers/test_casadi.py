"""CasADi's restatement of our dynamics and the multiple-shooting NLP."""
import numpy as np
import pytest

from peer_cases import STARTS, tiny

ca = pytest.importorskip("casadi", reason="the peers extra is not installed (pip install -e '.[peers]')")

from quattro_ros.peers.casadi_nmpc import CasadiNMPC, ode, rk4_step  # noqa: E402
from quattro_ros.systems import get_system, make_model  # noqa: E402


def test_ode_is_our_dynamics(system_name):
    system = get_system(system_name)
    model = make_model(system)
    rng = np.random.default_rng(3)
    xs, us = ca.SX.sym("x", system.n), ca.SX.sym("u", system.m)
    f = ca.Function("f", [xs, us], [ode(system_name, xs, us, list(system.params))])
    F = rk4_step(system)
    for _ in range(5):
        x = rng.uniform(-0.5, 0.5, system.n)
        u = system.u_goal + rng.uniform(-1.0, 1.0, system.m)
        np.testing.assert_allclose(np.asarray(f(x, u)).ravel(), model.continuous(x, u), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.asarray(F(x, u)).ravel(), model.step(x, u), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("solver", ["ipopt", "fatrop"])
def test_nmpc_reaches_ilqrs_optimum(solver):
    mpc, ocp = tiny("cartpole")
    x0 = STARTS["cartpole"]
    ref = mpc.solve(x0, 0.0)
    r = CasadiNMPC(ocp, solver).solve(x0, 0.0)
    assert r.converged
    assert abs(ocp.cost_of(x0, r.U, ocp.Xref(0.0)) - ref.cost) <= 1e-5 * ref.cost
