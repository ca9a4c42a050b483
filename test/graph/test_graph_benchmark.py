"""``quattro bench graph``'s overhead measurement, on a short lockstep run of the real nodes."""
from __future__ import annotations

import math

import pytest

from graph_helpers import MIDDLEWARES, fresh_domain


@pytest.mark.parametrize("middleware", MIDDLEWARES)
@pytest.mark.parametrize("monitor", [False, True], ids=["nodes-alone", "with-monitor"])
def test_graph_overhead_pairs_every_period(tmp_path, monkeypatch, monitor, middleware):
    from quattro_ros.bench.graph import graph_overhead

    monkeypatch.setenv("ROS_DOMAIN_ID", str(fresh_domain()))
    r = graph_overhead(samples=80, tmp=tmp_path, monitor=monitor, middleware=middleware)
    assert r["monitor"] is monitor and r["middleware"] == middleware
    # Lockstep: one state, one solve and one command per period, paired one to one.
    assert 75 <= r["samples"] <= 81
    for key in ("round_trip_ms_p50", "round_trip_ms_p99", "solve_ms_p50", "overhead_ms_p50", "overhead_ms_p99"):
        assert math.isfinite(r[key]) and r[key] > 0, (key, r)
    assert r["round_trip_ms_p50"] > r["solve_ms_p50"]
    assert r["overhead_ms_p99"] >= r["overhead_ms_p50"]
    # Without a monitor the simulator must not wait for a third subscriber (5 s start timeout).
    assert (tmp_path / "logs").is_dir()
    assert "starting anyway" not in "".join(p.read_text() for p in (tmp_path / "logs").glob("sim_node.*.log"))
