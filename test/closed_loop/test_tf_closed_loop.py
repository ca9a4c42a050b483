"""iLQR-TF with the shipped models, in closed loop with the MuJoCo plant.

The transformer must actually carry the iterations (most of them predicted,
not fallen back), and the closed loop must meet the same thresholds as exact
iLQR from the same starts. The full sets and the iteration / cost ratios are
in ``quattro bench tf``.
"""
import pytest

from quattro_ros.control.metrics import closed_loop_cost
from quattro_ros.control.policies import MPCPolicy
from quattro_ros.tools.collect import cartpole_grid_starts, quadrotor_lhs_starts
from quattro_ros.systems import get_system
from quattro_ros.assembly.factory import default_model_path, make_mpc
from sim_bridge.closed_loop import run_closed_loop

CASES = {
    "cartpole": (lambda: cartpole_grid_starts()[[0, 130, 310, 440]], 5.0),
    # Held-out starts: the training data used seed 0.
    "quadrotor": (lambda: quadrotor_lhs_starts(100, seed=1)[[3, 41, 77]], 6.0),
}


# Every shipped model of each system: the default (paper config) and the small fast one.
MODELS = [("cartpole", "cartpole"), ("cartpole", "cartpole_small"), ("quadrotor", "quadrotor"),
          ("quadrotor", "quadrotor_small")]


@pytest.mark.parametrize("name, model", MODELS, ids=[m for _, m in MODELS])
def test_shipped_model_controls_the_plant(name, model):
    system = get_system(name)
    assert (default_model_path(name) / "model_card.json").is_file(), "the default model is missing"
    path = default_model_path(name).parent / model
    assert (path / "model_card.json").is_file(), f"the shipped model {model} is missing"
    tf, notes = make_mpc(system, "ilqr_tf", backend="torch", model_path=path)
    assert not notes, notes
    exact, _ = make_mpc(system, "ilqr")
    tf.warmup()
    exact.warmup()
    starts, duration = CASES[name]
    for x0 in starts():
        results = {}
        for label, mpc in (("tf", tf), ("exact", exact)):
            mpc.reset()
            run = run_closed_loop(system, MPCPolicy(mpc), x0, duration)
            m = run.evaluate(name)
            its = sum(i["iterations"] for i in run.infos)
            predicted = sum(i["predicted_iterations"] for i in run.infos)
            cost = closed_loop_cost(run.X, run.U, run.Xref, system.u_goal, system.cost.Q, system.cost.R)
            results[label] = (m, its, predicted, cost)
        m, its, predicted, cost = results["tf"]
        assert m["success"], f"iLQR-TF from {x0}: {m}"
        assert predicted >= 0.5 * its, f"only {predicted} of {its} iterations used the transformer"
        assert cost <= 1.10 * results["exact"][3], (cost, results["exact"][3])
