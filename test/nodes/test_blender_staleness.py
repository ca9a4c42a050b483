"""The blender never blends an MPC answer far older than the state in hand, whatever ``stale_timeout`` asks.

The by-hand fault (``quattro bench faults``, "by hand"): the README's three ``ros2 run`` lines with the
blender's ``stale_timeout:=0.1`` (10 cart-pole periods), both cores busy, the MPC killed after its first few
answers. Its answers came 4 to 7 periods late; the last one, for a state the pole was swinging through, went
on acting open loop until it was 10 periods old, and the pole fell. Here the blender itself (DDS middleware, in
this process) gets states, costs and solutions in the order the graph delivers them, on a MuJoCo plant.
"""
import random

import numpy as np
import pytest

from quattro_msgs_py import conversions as cv


@pytest.fixture()
def blender(monkeypatch):
    """``start(**params)`` -> a BlenderNode in this process whose commands are kept in ``node.sent``."""
    pytest.importorskip("cyclonedds")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(random.randint(150, 232)))  # nothing else to talk to
    monkeypatch.setenv("QUATTRO_MIDDLEWARE", "dds")
    from quattro_ros.nodes.blender_node import BlenderNode
    nodes = []

    class Sent(list):
        def publish(self, msg):
            self.append(np.array(msg.data, dtype=float))

    def start(**params):
        params.setdefault("realtime_priority", 0)
        node = BlenderNode(argv=["--ros-args"] + [a for k, v in params.items() for a in ("-p", f"{k}:={v}")])
        node.sent = node.pub = Sent()
        nodes.append(node)
        return node

    yield start
    for node in nodes:
        node.node.destroy()


def give_state(node, x, t):
    """A state arrives and the blender answers it (``run``'s loop does the same)."""
    for _topic, msg in node.contract.state_messages(node.node.types, x, t):
        node.on_state(msg)
    node.on_new_state()


def give_answer(node, u, stamp, J):
    types = node.node.types
    node.on_cost(cv.cost_to_msg(types, J))
    node.on_solution(cv.solution_to_msg(types, np.atleast_1d(u), stamp, node.actuators))


def test_an_answer_is_not_blended_past_the_cap_whatever_stale_timeout_says(blender):
    from quattro_ros.nodes.blender_node import MAX_STALE_PERIODS
    assert MAX_STALE_PERIODS <= 2        # 3 periods old already dropped the pole from 0.5 rad (offline)
    node = blender(stale_timeout=0.1)
    period = node.system.control_period
    assert node.stale_timeout == pytest.approx(MAX_STALE_PERIODS * period)
    x = np.array([0.0, 0.0, -0.2, -3.0])     # swinging through upright: LQR pushes the other way
    give_state(node, x, 0.06)
    give_answer(node, 20.0, 0.06, 5.0)        # the answer to this state (w = 1) goes out at once, then the MPC dies
    assert node.mode == "blend" and node.sent[-1][0] == pytest.approx(20.0)
    blended = []
    for k in range(7, 20):
        t = round(k * period, 6)
        give_state(node, x, t)
        if node.mode == "blend":
            blended.append(t)
            assert node.sent[-1][0] == pytest.approx(20.0)
    assert blended and max(blended) == pytest.approx(0.06 + MAX_STALE_PERIODS * period)
    assert node.mode == "lqr" and node.counts["to_lqr"] == 1
    values, _, _ = node.diagnostic_values()
    assert float(values["stale_timeout_s"]) == pytest.approx(MAX_STALE_PERIODS * period)


def test_a_shorter_stale_timeout_and_runtime_changes_are_honoured_up_to_the_cap(blender):
    from quattro_ros.nodes.blender_node import MAX_STALE_PERIODS, STALE_PERIODS
    node = blender(stale_timeout=0.015)
    period = node.system.control_period
    assert node.stale_timeout == pytest.approx(0.015)
    assert node.node.set_parameters({"stale_timeout": 0.0}) == (True, "")
    assert node.stale_timeout == pytest.approx(STALE_PERIODS * period)
    assert node.node.set_parameters({"stale_timeout": 60.0}) == (True, "")
    assert node.stale_timeout == pytest.approx(MAX_STALE_PERIODS * period)


@pytest.mark.parametrize("late", [1, 2, 4])
def test_the_by_hand_kill_under_load_keeps_the_pole_up(blender, late):
    """The failing run replayed (``late`` 4): the plant from the system's default start, an MPC that answers
    each state ``late`` periods after it (solving the newest state as soon as it is free; the blender uses the
    answer from the next state on), killed after its third answer."""
    from quattro_ros.nodes.blender_node import MAX_STALE_PERIODS
    from quattro_ros.assembly.factory import make_mpc
    from sim_bridge.physics import Physics
    node = blender(stale_timeout=0.1)
    s = node.system
    mpc, _ = make_mpc(s, "ilqr")
    plant = Physics(s)
    plant.reset(s.start)
    x = np.empty(s.n)
    answers, in_flight, theta = 0, None, []
    for k in range(300):
        t = round(k * s.control_period, 6)
        plant.state(x)
        give_state(node, x.copy(), t)          # answered at once, with the newest usable answer
        if in_flight is not None and in_flight[0] <= k:
            _, u, stamp, J = in_flight         # arrives during this period, for an older state: acts from the next
            give_answer(node, u, stamp, J)
            in_flight, answers = None, answers + 1
        if in_flight is None and answers < 3:  # the MPC takes the newest state; SIGKILL after its third answer
            r = mpc.solve(x.copy(), t)
            in_flight = (k + late, r.u, t, r.cost)
        plant.apply(node.sent[-1])
        plant.step(1)
        theta.append(abs(x[2]))
    assert max(theta) < 0.5, f"the pole fell: max |theta| {max(theta):.2f} rad"
    assert theta[-1] < 0.05
    assert answers == 3 and node.mode == "lqr"
    # answers that act more than MAX_STALE_PERIODS old are never blended; younger ones are
    assert (node.counts["to_blend"] > 0) == (late + 1 <= MAX_STALE_PERIODS)
