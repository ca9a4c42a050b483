"""The pusher arm in Crocoddyl: MuJoCo's dynamics less its damping, our cost exactly, our optimum."""
import mujoco
import numpy as np
import pytest

pytest.importorskip("crocoddyl", reason="the peers extra is not installed (pip install -e '.[peers]')")

from quattro_ros.assembly.factory import make_mpc  # noqa: E402
from quattro_ros.control import ilqr  # noqa: E402
from quattro_ros.peers import crocoddyl_ocp  # noqa: E402
from quattro_ros.peers.crocoddyl_arm import CrocoddylArmMPC  # noqa: E402
from quattro_ros.peers.problem import OCP  # noqa: E402
from sim_bridge.task import load_task  # noqa: E402

BROKEN = crocoddyl_ocp.self_check()
pytestmark = pytest.mark.skipif(BROKEN is not None, reason=str(BROKEN))
TASK = "robots/pusher_reach.yaml"


def arm(horizon=None, damping=True, **settings):
    system = load_task(TASK)
    if not damping:
        system.compile()
        system._model.dof_damping[:] = 0.0     # every copy the MPC and the checks compile has none
    mpc, _ = make_mpc(system, "ilqr", "mujoco", horizon=horizon, **settings)
    ocp = OCP.from_mpc(mpc)
    return system, mpc, ocp


def mujoco_rollout(system, x0, U):
    model = system.compile()
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = system.state_to_mj(x0)
    X = [x0]
    for u in U:
        data.ctrl[:] = u
        mujoco.mj_step(model, data)
        X.append(system.state_from_mj(data.qpos, data.qvel))
    return np.array(X)


def test_dynamics_are_mujocos_less_its_damping():
    U = np.random.default_rng(0).uniform(-2.0, 2.0, (25, 7))
    for damping in (False, True):
        system, _, ocp = arm(damping=damping)
        peer = CrocoddylArmMPC(ocp)
        err = np.abs(peer.rollout(system.start, U) - mujoco_rollout(system, system.start, U)).max()
        if damping:
            assert err > 1e-2           # what the Pinocchio model lacks, as the docs say
        else:
            assert err < 1e-9


def test_its_objective_is_our_cost():
    system, _, ocp = arm()
    peer = CrocoddylArmMPC(ocp)
    x0 = system.start.copy()
    x0[7:9] = [0.01, -0.02]             # the puck off its place: a constant outside the arm
    U = np.random.default_rng(1).uniform(-1.0, 1.0, (25, 7))
    ours = ilqr.evaluate(ocp.problem(ocp.Xref(0.0)), peer.rollout(x0, U), U)
    np.testing.assert_allclose(peer.own_cost(x0, U) + peer.outside_cost(x0), ours, rtol=1e-10)


def test_boxfddp_reaches_ilqrs_optimum_without_damping():
    # the full horizon: its plans reach the joint limits, which only the barrier keeps them within
    system, mpc, ocp = arm(damping=False, max_iterations=200, tolerance=1e-10, tolerance_abs=1e-12)
    ref = mpc.solve(system.start, 0.0)
    r = CrocoddylArmMPC(ocp, max_iterations=200, th_stop=1e-12).solve(system.start, 0.0)
    assert np.all(np.abs(r.U) <= 2.0)
    assert abs(ocp.cost_of(system.start, r.U, ocp.Xref(0.0)) - ref.cost) <= 0.01 * ref.cost
