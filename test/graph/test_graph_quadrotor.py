"""Quadrotor over topics: hover from an off-hover start, then figure-eight tracking switched on
at run time through the ``reference`` parameter of the MPC and the blender (exact iLQR)."""
from __future__ import annotations

import numpy as np
import pytest
from graph_helpers import MIDDLEWARES

from quattro_ros.control.metrics import evaluate_run

TRACKING_RMS_LIMIT = 0.05     # m, RMS position error after the first 2 s (quattro_ros.control.metrics)


@pytest.mark.parametrize("middleware", MIDDLEWARES)
def test_quadrotor_hover_then_figure_eight(graph_factory, middleware):
    g = graph_factory("quadrotor", "lockstep", ["solver:=ilqr"], duration=0.0, middleware=middleware)
    g.wait_sim_time(5.0, 150)
    t, X = g.trajectory()
    assert np.allclose(X[0, :3], [0.2, -0.2, 0.3])                   # the off-hover start (config)
    hover = evaluate_run("quadrotor", t, X, g.reference_states(t, "hover"))
    assert hover["success"], hover                                   # < 1 cm within 5 s, < 5 mm steady

    for node in ("mpc_node", "blender_node"):
        assert g.set_param(node, "reference", "figure8") == (True, "")
    t_switch = g.sim_time()
    g.wait_sim_time(t_switch + 10.0, 120)                            # one 8 s lap after a 2 s transient
    t, X = g.trajectory(t_switch + 0.05)
    track = evaluate_run("quadrotor", t, X, g.reference_states(t, "figure8"), tracking=True)
    assert track["tracking_rms_error"] < TRACKING_RMS_LIMIT, track
    assert np.ptp(X[:, 0]) > 0.8 and np.ptp(X[:, 1]) > 0.4            # it flew the eight, not hovered
    mpc = g.diag("mpc_node")
    assert mpc["solver"] == "ilqr" and int(mpc["reference_updates"]) >= 1
    assert int(g.diag("sim_node")["timeouts"]) == 0


YAW_SPIN_START = [0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 4.0]   # yaw 3 rad, spinning 4 rad/s


@pytest.mark.parametrize("middleware", MIDDLEWARES)
def test_quadrotor_yaw_across_pi_matches_quattro_sim(graph_factory, middleware):
    """Spinning past yaw = pi: the graph's MPC reads the same canonical yaw from the wire as
    ``quattro sim`` reads from MuJoCo, so both keep turning the short way, to yaw 0 = 2 pi ahead
    (with an unwrapped yaw the MPC would turn back through pi to 0 behind)."""
    from quattro_ros.systems import get_system
    from quattro_ros.assembly.factory import make_policy
    from sim_bridge.closed_loop import run_closed_loop

    g = graph_factory("quadrotor", "lockstep", ["solver:=ilqr", f"sim_node:initial_state:={YAW_SPIN_START}"],
                      duration=0.0, middleware=middleware)
    g.wait_sim_time(3.0, 150)
    t, X = g.trajectory()
    assert np.allclose(X[0], YAW_SPIN_START)
    yaw = X[:, 8]
    assert yaw.max() > 3.05 and yaw.min() < -3.05                   # crossed +-pi on the wire
    assert np.unwrap(yaw)[-1] == pytest.approx(2 * np.pi, abs=0.02)

    policy, _, _ = make_policy("quadrotor", "blend")                 # the graph runs MPC + blender
    run = run_closed_loop(get_system("quadrotor"), policy, YAW_SPIN_START, 3.0)
    assert run.X[:, 8].min() < -3.05
    assert np.unwrap(run.X[:, 8])[-1] == pytest.approx(2 * np.pi, abs=0.02)
