"""Middleware selection, node naming, and round trips through the DDS path (their timing is
``quattro bench dds_latency``'s: a timed assertion here would fail whenever the test machine is busy)."""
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


def test_round_trips_complete():
    """Every state gets its command back from the echo process, and the result has the bench's shape.
    No bound on the times: the target is checked by ``quattro bench dds_latency`` (issue 27)."""
    import math

    from quattro_ros.bench.dds_latency import TARGET_RTT_P50_MS, measure, within_target
    result = measure(samples=50, rate_hz=100.0, reply_timeout_s=10.0)
    assert result["samples"] == result["received"] == 50, result
    assert all(math.isfinite(result[k]) and result[k] > 0 for k in ("rtt_ms_p50", "rtt_ms_p99", "rtt_ms_max")), result
    assert result["rtt_ms_p50"] <= result["rtt_ms_p99"] <= result["rtt_ms_max"]
    # the verdict the bench reports
    assert within_target({**result, "rtt_ms_p50": TARGET_RTT_P50_MS / 2})
    assert not within_target({**result, "rtt_ms_p50": TARGET_RTT_P50_MS * 2})
    assert not within_target({**result, "rtt_ms_p50": TARGET_RTT_P50_MS / 2, "received": 49})
