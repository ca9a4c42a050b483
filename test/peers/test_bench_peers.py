"""The bench's bookkeeping: missing peers are named, shifted warm starts keep the horizon, split runs merge."""
import json

import numpy as np
import pytest

from quattro_ros import peers
from quattro_ros.peers.problem import shift_stages
from quattro_ros.bench import peers as bench_peers
from quattro_ros.systems import InputError


def test_missing_packages_are_named(monkeypatch):
    monkeypatch.setitem(peers.REQUIRES, "osqp", ("no_such_module_for_quattro",))
    assert peers.missing("osqp") == ["no_such_module_for_quattro"]
    assert "no_such_module_for_quattro" in bench_peers.unavailable("osqp")
    assert "pip install -e '.[peers]'" in bench_peers.unavailable("osqp-rti")


def test_shift_stages_repeats_the_last_stage():
    a = np.arange(10.0).reshape(5, 2)
    b = shift_stages(a, 2)
    assert b.shape == a.shape
    np.testing.assert_array_equal(b[:3], a[2:])
    np.testing.assert_array_equal(b[3:], np.repeat(a[-1:], 2, axis=0))
    np.testing.assert_array_equal(shift_stages(a, 0), a)


def test_starts_are_the_correctness_sets_first():
    from quattro_ros.tools.collect import cartpole_grid_starts
    np.testing.assert_array_equal(bench_peers.starts("cartpole", 3), cartpole_grid_starts()[:3])
    assert bench_peers.starts("quadrotor", 20).shape == (20, 12)


def _run(tmp_path, name, cases, load, cpu="cpu A"):
    run = {"match": [{"system": c, "state": 0} for c in cases],
           "results": [{"case": c, "solver": "ilqr", "runs": 2} for c in cases],
           "skipped": {}, "match_failures": 0, "wall_s": 10.0 * len(cases), "command": f"bench {name}",
           "machine": {"cpu": cpu, "cores": 2, "load_start": load, "load_end": load + 1}}
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(run))
    return path


def test_merge_joins_runs_over_different_systems(tmp_path):
    a = _run(tmp_path, "q", ["quadrotor", "figure8"], 1.5)
    b = _run(tmp_path, "c", ["cartpole"], 2.0)
    out = bench_peers.merge([a, b])
    assert [r["case"] for r in out["results"]] == ["quadrotor", "figure8", "cartpole"]
    assert len(out["match"]) == 3
    assert out["machine"]["load_start"] == 2.0 and out["machine"]["load_end"] == 3.0  # the busier run's
    assert out["wall_s"] == 20.0
    assert out["command"] == "bench q & bench c"


def test_merge_refuses_a_case_twice_or_another_machine(tmp_path):
    a = _run(tmp_path, "c1", ["cartpole"], 1.0)
    b = _run(tmp_path, "c2", ["cartpole"], 1.0)
    with pytest.raises(InputError, match="'cartpole' is in both"):
        bench_peers.merge([a, b])
    c = _run(tmp_path, "q", ["quadrotor"], 1.0, cpu="cpu B")
    with pytest.raises(InputError, match="different machines"):
        bench_peers.merge([a, c])


def test_the_arm_runs_apart_from_the_built_in_systems():
    import argparse
    args = argparse.Namespace(systems=["cartpole", "robots/pusher_reach.yaml"], starts=1)
    with pytest.raises(SystemExit, match="apart from the built-in systems"):
        bench_peers.run_suite(args)
