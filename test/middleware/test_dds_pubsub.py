"""Publish/subscribe through the DDS middleware between two processes, on loopback, in a private domain."""
import time

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from quattro_msgs_py import conversions as cv, qos, topics  # noqa: E402
from quattro_ros.middleware.dds_node import DdsNode  # noqa: E402

# Waits below bound a failure only (a passing run takes about a second once the child is ready); they
# count from the child's READY, since its start (imports) takes seconds more on a loaded machine.
EXCHANGE_S = 60.0

PUBLISHER = """
    import time, numpy as np
    from quattro_msgs_py import conversions as cv, qos, topics
    from quattro_ros.middleware.dds_node import DdsNode
    node = DdsNode("sim_node", argv=["--ros-args", "-r", "__ns:=/cartpole"])
    pub = node.create_publisher(topics.JOINT_STATE, topics.STATE, qos.STATE)
    cmd_seen = []
    node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.COMMAND,
                             lambda m: cmd_seen.append(cv.msg_to_command(m, 1, "force")[0]), qos.COMMAND)
    print("READY", flush=True)
    deadline = time.monotonic() + 150
    i = 0
    while time.monotonic() < deadline and not cmd_seen:
        pub.publish(cv.cartpole_to_joint_state(node.types, [i, 0.5, -0.25, 1.0]))
        i += 1
        node.spin_once(0.02)
    print("COMMAND", cmd_seen[0] if cmd_seen else None, flush=True)
"""


def test_two_processes_exchange_state_and_command(domain_id, python_process):
    node = DdsNode("mpc_node", namespace="/cartpole", argv=[])
    states = []
    node.create_subscription(topics.JOINT_STATE, topics.STATE, lambda m: states.append(cv.msg_to_state("cartpole", m)),
                             qos.STATE)
    cmd = node.create_publisher(topics.FLOAT64_MULTI_ARRAY, topics.COMMAND, qos.COMMAND)
    proc = python_process(PUBLISHER, ready=True)
    deadline = time.monotonic() + EXCHANGE_S
    while len(states) < 3:
        assert time.monotonic() < deadline and proc.poll() is None, \
            f"{len(states)} states from the other process in {EXCHANGE_S:g} s; exit code {proc.poll()}"
        node.spin_once(0.05)
    np.testing.assert_array_equal(states[-1][1:], [0.5, -0.25, 1.0])
    assert states[-1][0] > states[0][0]           # consecutive, fresh messages
    deadline = time.monotonic() + EXCHANGE_S
    while proc.poll() is None and time.monotonic() < deadline:
        cmd.publish(cv.command_to_msg(node.types, [7.25], "force"))
        node.spin_once(0.05)
    out, err = proc.communicate(timeout=30)
    assert "COMMAND 7.25" in out, err
    node.destroy()


def test_qos_best_effort_reader_matches_reliable_writer(domain_id):
    """The /clock pairing: reliable publisher, best-effort use_sim_time subscriber."""
    a, b = DdsNode("a", argv=[]), DdsNode("b", argv=[])
    got = []
    pub = a.create_publisher(topics.CLOCK_TYPE, topics.CLOCK, qos.CLOCK_PUB)
    b.create_subscription(topics.CLOCK_TYPE, topics.CLOCK, lambda m: got.append(cv.clock_seconds(m)), qos.CLOCK_SUB)
    deadline = time.monotonic() + 30
    while not got and time.monotonic() < deadline:
        pub.publish(cv.clock_msg(a.types, 1.5))
        b.spin_once(0.05)
    assert 1.5 in got, got
    assert pub.get_subscription_count() >= 1   # >= : another team's test may share the random domain
    a.destroy()
    b.destroy()


def test_configured_domains_are_listed(domain_id, monkeypatch):
    """A domain configured by this process is reported, so that code with its own configuration
    (the independent wire-format subscriber) can keep off it."""
    from quattro_ros.middleware.dds_domain import configured_domains

    monkeypatch.delenv("CYCLONEDDS_URI", raising=False)
    assert domain_id not in configured_domains()
    node = DdsNode("probe", argv=[], domain_id=domain_id)
    try:
        assert domain_id in configured_domains()
    finally:
        node.destroy()
    assert domain_id in configured_domains()       # a Cyclone domain stays configured for the process


def test_a_probe_leaves_the_domain_unconfigured(domain_id, monkeypatch):
    """pick_free_domain's probe (participants_on) configures an unconfigured domain for itself only: after
    it the domain can still be configured otherwise (the independent wire-format subscriber does)."""
    from cyclonedds.domain import Domain

    from quattro_ros.middleware.dds_domain import configured_domains, delete_entity, participants_on
    from quattro_ros.middleware.loopback import LOOPBACK_CONFIG

    monkeypatch.delenv("CYCLONEDDS_URI", raising=False)
    assert participants_on(domain_id, 0.1) == 0         # the fixture's pick: nobody answered there
    assert domain_id not in configured_domains()
    delete_entity(Domain(domain_id, LOOPBACK_CONFIG))  # PRECONDITION_NOT_MET if the probe had kept it
    node = DdsNode("probe", argv=[], domain_id=domain_id)
    try:
        assert participants_on(domain_id, 5.0) == 1      # a configured domain: probed with its configuration
        assert domain_id in configured_domains()
    finally:
        node.destroy()
