"""Quadrotor over topics: hover from an off-hover start, then figure-eight tracking switched on
at run time through the ``reference`` parameter of the MPC and the blender (exact iLQR)."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import MIDDLEWARES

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
