"""The rclpy adapter against a minimal stand-in for rclpy's API (:mod:`rclpy_standin`).

This checks the adapter's own logic - QoS mapping, descriptors, the (ok, reason) callback wrapping,
choices, the int-for-float override leniency - not rclpy itself. The parameter contract both
middlewares keep is in test_parameter_contract.py.
"""
import types as pytypes

import pytest

from rclpy_standin import adapter  # noqa: F401 - the fixture


def test_rclpy_adapter(adapter):
    from quattro_msgs_py import qos
    node = adapter.create_node("mpc_node", namespace="/cartpole")
    assert node.backend == "rclpy" and node.fully_qualified_name == "/cartpole/mpc_node"
    assert node.declare_parameter("dt", 0.01, "step", value_range=(0.001, 1.0)) == 1.0   # int override -> float
    assert node.declare_parameter("horizon", 30, value_range=(1, 100, 1)) == 30
    assert node.declare_parameter("solver", "ilqr", choices=["ilqr", "ilqr_tf"]) == "ilqr"
    descriptors = {name: d for kind, name, d in node._node.created if kind == "descriptor"}
    assert [(r.from_value, r.to_value) for r in descriptors["dt"].floating_point_range] == [(0.001, 1.0)]
    assert descriptors["horizon"].integer_range[0].step == 1
    assert descriptors["solver"].additional_constraints == "one of: ilqr, ilqr_tf"

    node.add_on_set_parameters_callback(lambda new: (new.get("horizon") != 13, "no 13"))
    assert node.set_parameters({"horizon": 40}) == (True, "") and node.get_parameter("horizon") == 40
    assert node.set_parameters({"horizon": 13}) == (False, "no 13") and node.get_parameter("horizon") == 40
    ok, reason = node.set_parameters({"solver": "sqp"})
    assert not ok and "not one of" in reason

    node.create_publisher("std_msgs/Float64MultiArray", "mpc/command", qos.CLOCK_SUB)
    _, cls, topic, profile = node._node.created[-1]
    assert (cls, topic, profile["depth"], profile["reliability"].name) == \
        ("Float64MultiArrayClass", "mpc/command", 1, "BEST_EFFORT")


def test_spin_once_takes_every_waiting_callback_in_batches(adapter):
    """One spin_once runs every callback ready at its first wait, then batches without waiting until one
    finds nothing (the DDS middleware's semantics); a callback's exception reaches the caller."""
    node = adapter.create_node("blender_node")
    ex, ran = node._executor, []
    node._node.context = pytypes.SimpleNamespace(ok=lambda: True)
    ex.ready = [[lambda: ran.append(1), lambda: ran.append(2)], [lambda: ran.append(3)], [], [lambda: ran.append(4)]]
    node.spin_once(0.05)
    assert ran == [1, 2, 3] and ex.waits == [0.05, 0.0, 0.0]      # the 4th is for the next spin
    node.spin_once(0.05)
    assert ran == [1, 2, 3, 4]

    ex.ready = [[lambda: ran.append(0)] for _ in range(node.DRAIN_LIMIT + 10)]
    ex.waits.clear()
    node.spin_once(0.05)                                             # a flood: bounded
    assert len(ex.waits) == node.DRAIN_LIMIT + 1

    def boom():
        raise ValueError("callback failed")
    ex.ready = [[boom]]
    with pytest.raises(ValueError, match="callback failed"):
        node.spin_once(0.05)


def test_shutdown_after_rclpys_own_sigint_shutdown_does_not_raise(adapter):
    """rclpy's SIGINT handling shuts the context down from its own thread: between our ok() and our
    shutdown() it may already have, and rclpy.shutdown then raises. That must not kill the node (it did,
    exit code 1, under ros2 launch); a failure with the context still up must still raise."""
    import rclpy
    from quattro_ros.middleware import rclpy_node

    class RCLError(RuntimeError):
        pass

    uninstalled = []
    rclpy.uninstall_signal_handlers = lambda: uninstalled.append(True)

    def shut_down_already():
        rclpy._ok = False                  # what the signal thread did a moment ago
        raise RCLError("failed to shutdown: rcl_shutdown already called on the given context")
    rclpy._ok, rclpy.shutdown = True, shut_down_already
    rclpy_node.shutdown()
    assert uninstalled and not rclpy.ok()

    def broken():
        raise RCLError("some other failure")
    rclpy._ok, rclpy.shutdown = True, broken
    with pytest.raises(RCLError):
        rclpy_node.shutdown()
