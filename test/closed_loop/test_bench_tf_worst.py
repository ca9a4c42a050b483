"""``quattro bench tf`` reports the worst start's ratios beside the ones over all starts."""
import numpy as np

from quattro_ros.bench.tf import closed_loop_table, with_ratios


def runs(costs, iterations):
    return {"starts": len(costs), "success": len(costs), "iterations_mean": float(np.mean(iterations)),
            "cost_total": float(np.sum(costs)), "worst_final_error": 1e-5, "fallbacks": 0,
            "costs": list(costs), "iterations": list(iterations)}


def test_worst_start_is_named_beside_the_mean():
    starts = np.array([[0.1, 0.0], [0.2, 0.0], [0.3, 0.0]])
    # Start 1 costs 5 % more with iLQR-TF, start 2 takes 1.5x the iterations; over all starts both
    # ratios look harmless (the large costs of start 0 dominate the total).
    out = with_ratios({"ilqr": runs([1000.0, 10.0, 20.0], [1.0, 1.0, 1.0]),
                       "ilqr_tf": runs([1000.0, 10.5, 20.0], [1.0, 1.0, 1.5])}, starts)
    assert out["cost_ratio"] < 1.001
    assert out["worst_cost"] == {"index": 1, "ratio": 1.05, "start": [0.2, 0.0]}
    assert out["worst_iterations"]["index"] == 2 and out["worst_iterations"]["ratio"] == 1.5
    text = closed_loop_table({"quadrotor": out})
    row = text.splitlines()[2]
    assert "1.0500 (#1)" in row and "1.50x (#2)" in row, row
    assert "quadrotor #1 = [0.2, 0]" in text and "quadrotor #2 = [0.3, 0]" in text, text


def test_a_start_where_tf_is_better_is_not_the_worst():
    out = with_ratios({"ilqr": runs([10.0, 10.0], [1.2, 1.0]), "ilqr_tf": runs([9.0, 10.1], [1.0, 1.1])})
    assert out["worst_cost"]["index"] == 1 and abs(out["worst_cost"]["ratio"] - 1.01) < 1e-12
    assert out["worst_iterations"]["index"] == 1 and "start" not in out["worst_iterations"]


def test_a_start_at_the_goal_costs_nothing_with_both_and_is_no_worst():
    out = with_ratios({"ilqr": runs([0.0, 10.0], [1.0, 1.0]), "ilqr_tf": runs([0.0, 10.2], [1.0, 1.0])})
    assert out["worst_cost"]["index"] == 1 and abs(out["worst_cost"]["ratio"] - 1.02) < 1e-12
    out = with_ratios({"ilqr": runs([0.0, 10.0], [1.0, 1.0]), "ilqr_tf": runs([1e-9, 10.0], [1.0, 1.0])})
    assert out["worst_cost"] == {"index": 0, "ratio": float("inf")}
