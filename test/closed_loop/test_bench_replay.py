"""``quattro bench iteration``'s replay: configurations taking turns of a few states must each
solve exactly as they would alone (their own warm starts), with the time split per iteration."""
import numpy as np

from quattro_ros.systems import get_system
from quattro_ros.bench.suites import replay, replay_side_by_side
from quattro_ros.evaluation.recorded_run import record_states
from quattro_ros.assembly.factory import make_mpc


def test_side_by_side_replay_keeps_each_warm_start():
    xs, ts = record_states("cartpole", 25)
    system = get_system("cartpole")

    def configs():
        return [make_mpc(system, "ilqr")[0], make_mpc(system, "ilqr", horizon=12, max_iterations=3)[0]]

    together = replay_side_by_side(configs(), xs, ts, block=4)     # seven turns each
    alone = [replay(mpc, xs, ts) for mpc in configs()]
    assert len(together) == 2
    for a, b in zip(together, alone):
        assert a["solves"] == b["solves"] == 25
        assert a["iterations_mean"] == b["iterations_mean"]
        assert a["fallbacks"] == b["fallbacks"] == 0
        assert 0 < a["p10_ms"] <= a["median_ms"] <= a["p90_ms"]
        assert a["mean_ms"] > 0 and np.isfinite(a["solve_ms_total"])
        assert set(a["phase_ms"]) == {"linearize", "backward", "predict", "forward"}
    # The two configurations solve differently (else the equality above proves nothing).
    assert together[0]["iterations_mean"] != together[1]["iterations_mean"]
