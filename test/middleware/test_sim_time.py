"""use_sim_time: node.now() and timers follow /clock."""
import time

import pytest

pytest.importorskip("cyclonedds")

from quattro_msgs_py import conversions as cv, qos, topics  # noqa: E402
from quattro_ros.middleware.dds_node import DdsNode  # noqa: E402


def _spin_until(nodes, predicate, timeout=10.0):
    deadline = time.time() + timeout
    while time.time() < deadline and not predicate():
        for n in nodes:
            n.spin_once(0.01)
    return predicate()


def test_now_and_timers_follow_clock(domain_id):
    sim = DdsNode("sim_node", argv=[])
    node = DdsNode("mpc_node", argv=["--ros-args", "-p", "use_sim_time:=true"])
    clock = sim.create_publisher(topics.CLOCK_TYPE, topics.CLOCK, qos.CLOCK_PUB)
    ticks = []
    node.create_timer(0.1, lambda: ticks.append(node.now()))
    assert node.get_parameter("use_sim_time") is True
    assert node.now() == 0.0                               # no /clock yet: time is zero, timers wait
    node.spin_once(0.15)
    assert ticks == []

    def publish(t):
        clock.publish(cv.clock_msg(sim.types, t))
        return _spin_until([node], lambda: abs(node.now() - t) < 1e-9, 5.0)

    # Discovery may drop the first samples (best effort): republish, but not forever.
    deadline = time.monotonic() + 30.0
    while not publish(100.0):
        assert time.monotonic() < deadline, "no /clock sample reached the node within 30 s"
    assert node.now() == 100.0
    for k in range(1, 6):
        assert publish(100.0 + 0.05 * k)
    # sim time advanced 0.25 s while wall time advanced little: the 0.1 s timer fired by sim time
    assert len(ticks) == 2 and all(100.0 < t <= 100.25 + 1e-9 for t in ticks)

    assert node.set_parameters({"use_sim_time": False}) == (True, "")
    assert abs(node.now() - time.time()) < 1.0
    sim.destroy()
    node.destroy()


def test_wall_timer_period(domain_id):
    node = DdsNode("timer_node", argv=[])
    stamps = []
    node.create_timer(0.02, lambda: stamps.append(time.monotonic()))
    _spin_until([node], lambda: len(stamps) >= 6, 5.0)
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert len(stamps) >= 6 and 0.01 < sum(gaps) / len(gaps) < 0.04
    node.destroy()
