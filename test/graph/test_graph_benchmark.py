"""``quattro bench graph``'s overhead measurement, on a short lockstep run of the real nodes."""
from __future__ import annotations

import math

import numpy as np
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
    # mpc_node's per-solve record: what each solve did, beside its timings (exact iLQR: nothing predicted).
    rec = np.load(tmp_path / "mpc.npz")
    assert len(rec["t"]) == len(rec["cost"]) >= 75
    assert np.all(rec["iterations"] >= 1) and not rec["predicted_iterations"].any() and not rec["fallbacks"].any()
    assert set(np.unique(rec["recycled_first"])) <= {0.0} and np.all(np.isfinite(rec["cost"]) & (rec["cost"] >= 0))
    assert rec["lqr_start"][0] in (0.0, 1.0) and set(np.unique(rec["lqr_start"])) <= {0.0, 1.0}
    # Without a monitor the simulator must not wait for a third subscriber (5 s start timeout).
    assert (tmp_path / "logs").is_dir()
    assert "starting anyway" not in "".join(p.read_text() for p in (tmp_path / "logs").glob("sim_node.*.log"))


def test_mujoco_part_runs_the_overlay_at_the_systems_rate(monkeypatch):
    """The MuJoCo-derivatives part: ``-p derivatives:=mujoco`` reads the overlay (exact iLQR) and the quadrotor
    keeps its own 50 Hz; iLQR-TF beside it is the same graph with ``-p solver:=ilqr_tf``."""
    from quattro_ros.bench.graph import sustained
    from quattro_ros.systems import get_system

    monkeypatch.setenv("ROS_DOMAIN_ID", str(fresh_domain()))
    r = sustained("quadrotor", "ilqr_tf", 2.0, ["derivatives:=mujoco"])
    assert r["rate_hz"] == 50 and r["periods"] == 100, r
    # The overlay's model (config/quadrotor_mujoco.yaml), not the shipped models/quadrotor.
    assert r["backend_status"] == "torch (models/quadrotor_small)" and not r["crashed"], r
    # 2 s are too short to settle (success: within 5 s), but the MPC must be flying it there.
    quad = get_system("quadrotor")
    assert r["final_state_error"] < 0.5 * np.linalg.norm(quad.start - quad.x_goal), r
    assert int(r["fallbacks"]) >= int(r["recycled_steps"]), r     # a recycled step answers a fallback


def test_graph_parts_not_run_come_from_the_saved_json(tmp_path, monkeypatch):
    """``--graph-parts mujoco`` on one middleware replaces only that part's rows of that middleware; the
    other rows keep their values and the stamp of the run that measured them."""
    import json
    from types import SimpleNamespace

    from quattro_ros.bench import graph

    def row(mw, run, day):
        return {"system": "quadrotor", "middleware": mw, "solver": "ilqr_tf", "backend": "torch", "rate_hz": 50,
                "duration_s": 120.0, "periods": 6000, "missed_pct": 0.0, "overruns": 0, "solve_ms_p50": 1.0,
                "solve_ms_p99": 2.0, "iterations_mean": "1.050", "fallbacks": "7", "recycled_steps": "5",
                "cpu_pct": {}, "final_state_error": 1e-9, "success": True, "run": run,
                "utc_start": f"{day} 02:00:00", "utc_end": f"{day} 02:10:00", "load_start": 0.5, "load_end": 0.6}

    overhead = {"label": "the three nodes (lockstep)", "middleware": "dds", "samples": 5000, "run": "old",
                "utc_start": "2026-12-16 01:00:00", "utc_end": "2026-12-16 01:30:00", "load_start": 0.2,
                "load_end": 2.0, **{f"{k}_ms_p{q}": 1.0 for k in ("round_trip", "solve", "overhead") for q in (50, 99)}}
    saved = {"overhead": [overhead], "mujoco": [row("dds", "old", "2026-12-16"), row("rclpy", "old", "2026-12-16")]}
    (tmp_path / "graph.json").write_text(json.dumps({"results": {"parts": saved}}))
    monkeypatch.setattr(graph, "measure", lambda parts, mws, duration: {
        p: [row(mw, "new", "2026-12-17") for mw in mws] for p in parts})
    args = SimpleNamespace(graph_parts=["mujoco"], middlewares=["dds"], out_dir=str(tmp_path), graph_duration=120.0)
    parts = graph.run_suite(args)["results"]["parts"]
    assert list(parts) == ["overhead", "mujoco"] and parts["overhead"] == [overhead]
    assert [(r["middleware"], r["run"]) for r in parts["mujoco"]] == [("rclpy", "old"), ("dds", "new")]
    md = graph.markdown(parts, ["dds", "rclpy"])
    assert "dds: old, 2026-12-16 01:00:00 to 01:30:00 UTC" in md
    assert "rclpy: old, 2026-12-16 02:00:00" in md and "dds: new, 2026-12-17 02:00:00" in md
    assert "| 7 (5) |" in md and "MuJoCo finite-difference derivatives" in md
    with pytest.raises(ValueError, match="unknown graph part"):
        graph.run_suite(SimpleNamespace(graph_parts=["bogus"], middlewares=["dds"], out_dir=str(tmp_path),
                                        graph_duration=1.0))
