"""The bench's bookkeeping: missing peers are named, shifted warm starts keep the horizon."""
import numpy as np

from quattro_ros import peers
from quattro_ros.peers.problem import shift_stages
from quattro_ros.bench import peers as bench_peers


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
