"""``quattro bench tracking``: which model flies which split, and what a short lap reports per split."""
from pathlib import Path

import numpy as np
import pytest

from quattro_ros.systems import InputError
from quattro_ros.bench.tracking import configurations, fly, models_by_prompt, resolve_splits


def test_shipped_quadrotor_models_cover_the_papers_splits():
    found = models_by_prompt("quadrotor")
    assert {p.name for p in found[1]} >= {"quadrotor", "quadrotor_small"}
    assert [p.name for p in found[10]] == ["quadrotor_p10"]
    assert all(p > 0 for p in found)


def test_a_split_without_a_model_takes_the_nearest_prompt_length():
    a, b = Path("m1"), Path("m15")
    splits = resolve_splits((10, 1, 8), {1: [a], 15: [b]})
    assert splits == [(10, 15, [b]), (1, 1, [a]), (8, 1, [a])]   # 8: a tie of 7 each way takes the shorter
    with pytest.raises(InputError, match="no quadrotor model"):
        resolve_splits((10,), {})


def test_short_lap_reports_each_split():
    found = models_by_prompt("quadrotor")
    small = [p for p in found[1] if p.name == "quadrotor_small"]
    configs = configurations([(1, 1, small)])
    results, first = fly(configs, laps=2, duration=2.5)
    exact, tf = results
    assert exact["split"] == "iLQR(50) exact" and tf["split"] == "iLQR(1)+TF(49) quadrotor_small"
    assert exact["predicted_share"] == 0 and exact["fallbacks_per_lap"] == 0
    assert tf["predicted_share"] > 0.5, tf
    for r in results:
        assert r["solves"] == 2 * 125 and r["laps"] == 2
        assert len(r["tracking_rmse_m"]) == 2 and all(0 < e < 0.05 for e in r["tracking_rmse_m"])
        assert 0 < r["solve_ms_median"] <= r["solve_ms_p99"]
    assert set(first) == {exact["split"], tf["split"]}
    run = first[tf["split"]]
    assert run.X.shape == (125, 12)
    assert np.isclose(run.Xref[-1, 0], 0.5 * np.sin(2 * np.pi / 8.0 * run.t[-1]))   # the figure-eight's x
