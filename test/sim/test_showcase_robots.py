"""The showcase robots (robots/*.yaml, MJCFs that Gymnasium ships), briefly: each loads with the sizes
the README gives and its controller makes the progress its task asks for."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnasium", reason="the showcase robots' MJCFs come with Gymnasium (pip install -e '.[robots]')")

from quattro_ros.assembly.factory import make_policy, resolve_system  # noqa: E402
from sim_bridge.closed_loop import run_closed_loop  # noqa: E402

ROBOTS = Path(__file__).resolve().parents[2] / "robots"


@pytest.mark.parametrize("task,sizes", [("double_pendulum", (3, 3, 1)), ("pusher_reach", (11, 11, 7)),
                                        ("ant_stand", (15, 14, 8))])
def test_showcase_task_loads_with_its_sizes(task, sizes):
    s = resolve_system(str(ROBOTS / f"{task}.yaml"))
    assert (s.origin.size, s.n // 2, s.m) == sizes
    assert resolve_system(task).fingerprint == s.fingerprint          # a shipped task's name works too


def test_the_double_pendulum_balances_from_a_held_out_start():
    s = resolve_system(str(ROBOTS / "double_pendulum.yaml"))
    policy, mpc, _ = make_policy(s, "ilqr", **s.mpc_params)
    x0 = s.state_from_mj(np.array([0.1, -0.1, 0.12]), np.zeros(3))
    m = run_closed_loop(s, policy, x0, 4.0, reference=mpc.reference).evaluate(s)
    assert m["success"], m


def test_the_pusher_brings_its_fingertip_to_the_target():
    s = resolve_system(str(ROBOTS / "pusher_reach.yaml"))
    policy, mpc, _ = make_policy(s, "ilqr", **s.mpc_params)
    run = run_closed_loop(s, policy, s.start, 1.5)
    start, end = (mpc.extra_cost.norms(x)["fingertip"] for x in (s.start, run.x_final))
    assert end < 0.25 * start and end < 0.05, (start, end)


def test_the_ant_recovers_toward_its_stance():
    s = resolve_system(str(ROBOTS / "ant_stand.yaml"))
    policy, mpc, _ = make_policy(s, "ilqr", **s.mpc_params)
    run = run_closed_loop(s, policy, s.start, 1.2)
    assert run.diverged_at is None
    nv = s.n // 2                       # the pose: the base and the legs, in the chart around the stance
    assert np.linalg.norm(run.x_final[:nv] - s.x_goal[:nv]) < 0.25 * np.linalg.norm(s.start[:nv] - s.x_goal[:nv])
