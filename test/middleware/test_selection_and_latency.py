"""Middleware selection, node naming, and a loose latency check of the DDS path."""
import pytest

pytest.importorskip("cyclonedds")

from quattro_ros import middleware  # noqa: E402
from quattro_ros.middleware.dds_node import DdsNode  # noqa: E402


def test_selection(monkeypatch, domain_id):
    monkeypatch.setenv("QUATTRO_MIDDLEWARE", "dds")
    node = middleware.create_node("mpc_node", namespace="cartpole", argv=["--ros-args", "-r", "__node:=mpc"])
    assert isinstance(node, DdsNode) and middleware.backend_name() == "dds"
    assert (node.name, node.namespace, node.fully_qualified_name) == ("mpc", "/cartpole", "/cartpole/mpc")
    assert node.resolve_topic_name("state") == "/cartpole/state"
    assert node.types.JointState is node.types["sensor_msgs/msg/JointState"] is node.types["sensor_msgs/JointState"]
    node.destroy()
    monkeypatch.setenv("QUATTRO_MIDDLEWARE", "ros1")
    with pytest.raises(ValueError, match="QUATTRO_MIDDLEWARE"):
        middleware.backend_name()
    monkeypatch.delenv("QUATTRO_MIDDLEWARE")
    expected = "rclpy" if middleware.rclpy_status()[0] else "dds"
    assert middleware.backend_name() == expected


def test_logger_and_undeclared(domain_id, capsys):
    node = DdsNode("log_node", namespace="/q", argv=["--ros-args", "--log-level", "debug"])
    node.get_logger().debug("hello debug")
    node.get_logger().warning("careful")
    err = capsys.readouterr().err
    assert "[DEBUG]" in err and "[q.log_node]: hello debug" in err and "[WARN]" in err
    with pytest.raises(ValueError, match="not declared"):
        node.get_parameter("nope")
    node.destroy()


def test_round_trip_latency_is_small():
    from quattro_ros.bench.dds_latency import measure
    result = measure(samples=200, rate_hz=200.0)
    assert result["received"] == 200
    # loose bound (the shared test machine is noisy); `python -m quattro_ros.bench.dds_latency` measures properly
    assert result["rtt_ms_p50"] < 10.0, result
