"""A frozen or killed MPC in a realtime graph: the blender's LQR keeps the pole up (both middlewares).

``quattro bench faults`` runs the same check many times, also with both cores busy; here one run of
each fault, during the transient from a tilted start, so that a stale MPC command would show.
"""
from __future__ import annotations

import pytest

from graph_helpers import MIDDLEWARES
from quattro_ros.bench.faults import THETA_LIMIT, fault_run


@pytest.mark.parametrize("middleware", MIDDLEWARES)
@pytest.mark.parametrize("fault", ["sigstop", "sigkill"])
def test_faulty_mpc_hands_over_to_lqr(fault, middleware, tmp_path):
    r = fault_run(fault, middleware, fault_at=0.3, log_dir=tmp_path)
    assert r["error"] is None, r["error"]
    assert r["theta_max"] < THETA_LIMIT, r
    assert r["sim_time_s"] is not None and r["sim_time_s"] > r["fault_at_s"] + 2.0, r
    if fault == "sigkill":
        assert r["blender_mode_end"] == "lqr", r              # no MPC left: LQR alone, and it says so
    else:
        assert r["stale_states"] is not None, r                # the resumed MPC reports in its diagnostics
