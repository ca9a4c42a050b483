"""The Pinocchio models and Crocoddyl problems: same dynamics, same coordinates, same optimum."""
import numpy as np
import pytest

from peer_cases import STARTS, tiny

pytest.importorskip("crocoddyl", reason="the peers extra is not installed (pip install -e '.[peers]')")

from quattro_ros.peers import crocoddyl_ocp as co  # noqa: E402

BROKEN = co.self_check()
pytestmark = pytest.mark.skipif(BROKEN is not None, reason=str(BROKEN))


def test_one_step_is_ours(system_name):
    mpc, ocp = tiny(system_name)
    peer = co.CrocoddylMPC(ocp)
    x = STARTS[system_name]
    u = ocp.system.u_goal + 0.2
    node = peer.problem.runningModels[0]
    data = node.createData()
    node.calc(data, peer.coords.to_croc(x), u)
    np.testing.assert_allclose(peer.coords.to_ours(np.asarray(data.xnext)), ocp.model.step(x, u), atol=1e-9)


def test_quadrotor_coordinates_and_their_jacobian():
    from quattro_ros.systems.rotations import rpy_to_mat, rpy_to_quat
    coords = co.QuadrotorCoordinates()
    s = STARTS["quadrotor"] + np.r_[0, 0, 0, 0.3, -0.2, 0.1, 0, 0, 0, 0.2, 0.1, -0.3]
    x = coords.to_croc(s)
    np.testing.assert_allclose(coords.to_ours(x), s, atol=1e-12)
    model = co.quadrotor_model(tiny("quadrotor")[1].system)[0]
    J = np.zeros((12, 12))
    h = 1e-6
    for i in range(12):
        d = np.zeros(12)
        d[i] = h
        J[:, i] = (coords.to_ours(model.integrate(x, d)) - coords.to_ours(model.integrate(x, -d))) / (2 * h)
    np.testing.assert_allclose(coords.jacobian(x), J, atol=1e-6)
    # Crocoddyl's state is [p, quaternion (x, y, z, w), body velocity, body rates], the quaternion that of
    # our roll, pitch, yaw (up to its sign), by our own formulas rather than Pinocchio's.
    q = rpy_to_quat(s[6:9])[[1, 2, 3, 0]]
    np.testing.assert_allclose(x[3:7] * np.sign(x[3:7] @ q), q, atol=1e-12)
    np.testing.assert_allclose(x[7:10], rpy_to_mat(s[6:9]).T @ s[3:6], atol=1e-12)


def test_boxfddp_reaches_ilqrs_optimum(system_name):
    mpc, ocp = tiny(system_name, horizon=10)
    x0 = STARTS[system_name]
    ref = mpc.solve(x0, 0.0)
    r = co.CrocoddylMPC(ocp, max_iterations=200, th_stop=1e-12).solve(x0, 0.0)
    assert abs(ocp.cost_of(x0, r.U, ocp.Xref(0.0)) - ref.cost) <= 0.01 * ref.cost
