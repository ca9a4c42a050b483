"""The side-by-side bench's statistics: the settled p99 leaves each start's transient out."""
from types import SimpleNamespace

import numpy as np
import pytest

from quattro_ros.bench import mujoco_tf


def record(ms):
    return SimpleNamespace(solve_ms=ms, iterations=1, timings_ms={"forward": ms}, fallbacks=0, recycled_fallbacks=0,
                           recycled_first=False, predicted_iterations=0, refresh=False, fallback_reasons=[])


@pytest.fixture
def fake_runs(monkeypatch):
    """Every run: 5 slow solves (100 ms) then 95 whose times are 1..95 ms."""
    def run_one(system, mpc, x0, duration, reference):
        return [record(100.0)] * 5 + [record(float(v)) for v in range(1, 96)], {"success": True}, 1.0
    monkeypatch.setattr(mujoco_tf, "run_one", run_one)


@pytest.mark.parametrize("settle", [0, 5, 50])
def test_settled_p99_leaves_out_each_starts_first_solves(fake_runs, settle):
    configs = [("ilqr t1", {"solver": "ilqr", "threads": 1})]
    starts = np.zeros((2, 4))
    row = mujoco_tf.compare("cartpole", configs, starts, 1.0, derivatives="analytic", settle=settle)["ilqr t1"]
    times = ([100.0] * 5 + list(range(1, 96))) * 2
    assert row["solves"] == 200
    assert row["solve_ms_p99"] == pytest.approx(np.percentile(times, 99))
    settled = (([100.0] * 5 + list(range(1, 96)))[settle:]) * 2
    assert row["solve_ms_p99_settled"] == pytest.approx(np.percentile(settled, 99))
    if settle >= 5:
        assert row["solve_ms_p99_settled"] <= 95.0 < row["solve_ms_p99"] == 100.0


def test_settle_must_not_be_negative(capsys):
    with pytest.raises(SystemExit):
        mujoco_tf.main(["--system", "cartpole", "--settle", "-1"])
    assert "--settle must be >= 0" in capsys.readouterr().err
