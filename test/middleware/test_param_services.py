"""Parameter services of a DDS node, driven through quattro param's client and CLI."""
import threading
import time

import pytest

pytest.importorskip("cyclonedds")

from quattro_ros import cli  # noqa: E402
from quattro_ros.middleware import dds_node  # noqa: E402
from quattro_ros.middleware.dds_node import DdsNode  # noqa: E402
from quattro_ros.middleware.param_client import ParameterClient  # noqa: E402


@pytest.fixture
def served_node(domain_id):
    node = DdsNode("mpc_node", argv=["--ros-args", "-r", "__ns:=/cartpole", "-p", "horizon:=30"])
    node.declare_parameter("horizon", 10, "MPC horizon (steps)", value_range=(1, 500))
    node.declare_parameter("dt", 0.01, "model time step (s)")
    node.declare_parameter("solver", "ilqr", choices=["ilqr", "ilqr_tf"])
    node.declare_parameter("model_path", "", read_only=True)
    seen = []

    def on_set(new):
        seen.append(dict(new))
        if new.get("horizon") == 13:
            return False, "horizon 13 is not allowed"
        return True, ""

    node.add_on_set_parameters_callback(on_set)
    stop = threading.Event()
    thread = threading.Thread(target=lambda: [node.spin_once(0.05) for _ in iter(stop.is_set, True)], daemon=True)
    thread.start()
    yield node, seen
    stop.set()
    thread.join(5)
    node.destroy()


def test_client_lists_gets_sets(served_node, domain_id):
    node, seen = served_node
    client = ParameterClient("/cartpole/mpc_node", domain_id,
                             services=("list_parameters", "get_parameters", "set_parameters", "describe_parameters"))
    try:
        assert client.wait_for_services(10)
        assert client.list() == ["dt", "horizon", "model_path", "solver", "use_sim_time"]
        assert client.get("horizon") == 30          # the command-line override won
        assert client.get("dt") == 0.01 and client.get("nope") is None

        assert client.set("horizon", 42) == (True, "")
        assert seen[-1] == {"horizon": 42} and node.get_parameter("horizon") == 42 and client.get("horizon") == 42

        ok, reason = client.set("horizon", 13)
        assert not ok and reason == "horizon 13 is not allowed"
        assert client.get("horizon") == 42 and node.get_parameter("horizon") == 42

        ok, reason = client.set("solver", "sqp")
        assert not ok and "not one of ['ilqr', 'ilqr_tf']" in reason and client.get("solver") == "ilqr"
        assert client.set("model_path", "x.pt") == (False, "parameter 'model_path' is read-only")
        ok, reason = client.set("dt", "fast")
        assert not ok and "double" in reason
        assert client.set("dt", 0.02) == (True, "") and node.get_parameter("dt") == 0.02

        d = client.describe("horizon")
        assert (d.name, d.type, d.description) == ("horizon", 2, "MPC horizon (steps)")
        assert [(r.from_value, r.to_value) for r in d.integer_range] == [(1, 500)]
    finally:
        client.close()


def test_atomic_set_and_types(served_node, domain_id):
    node, _ = served_node
    client = ParameterClient("/cartpole/mpc_node", domain_id,
                             services=("set_parameters_atomically", "get_parameter_types"))
    try:
        assert client.wait_for_services(10)
        from quattro_msgs_py.dds import message_class
        from quattro_ros.middleware.params import to_parameter_value
        Param, Value = message_class("rcl_interfaces/Parameter"), message_class("rcl_interfaces/ParameterValue")
        bad = [Param(name="dt", value=to_parameter_value(Value, 0.05)), Param(name="horizon", value=to_parameter_value(Value, 13))]
        result = client.call("set_parameters_atomically", parameters=bad).result
        assert not result.successful and node.get_parameter("dt") == 0.01   # all or nothing
        types = client.call("get_parameter_types", names=["dt", "horizon", "solver", "nope"]).types
        assert list(types) == [3, 2, 4, 0]
    finally:
        client.close()


def test_quattro_param_cli(served_node, domain_id, capsys):
    base = ["param", "--domain-id", str(domain_id), "--timeout", "10"]
    assert cli.main(base + ["set", "/cartpole/mpc_node", "solver", "ilqr_tf"]) == 0
    assert cli.main(base + ["get", "/cartpole/mpc_node", "solver"]) == 0
    assert cli.main(base + ["set", "/cartpole/mpc_node", "horizon", "13"]) == 1
    assert cli.main(base + ["list", "/cartpole/mpc_node"]) == 0
    out, err = capsys.readouterr()
    assert "Set parameter successful" in out and "ilqr_tf\n" in out and "horizon\nmodel_path\n" in out
    assert "Setting parameter failed: horizon 13 is not allowed" in err


def test_quattro_param_node_not_found(served_node, domain_id, capsys):
    start = time.time()
    assert cli.main(["param", "--domain-id", str(domain_id), "--timeout", "0.5", "get", "/nobody", "x"]) == 2
    err = capsys.readouterr().err
    assert "node /nobody not found on ROS domain" in err and "/cartpole/mpc_node" in err   # it lists who is there
    assert time.time() - start < 5


def test_parameter_events_published(served_node, domain_id):
    node, _ = served_node
    listener = DdsNode("listener", argv=[])
    events = []
    listener.create_subscription("rcl_interfaces/ParameterEvent", "/parameter_events", events.append, 1000)
    deadline = time.time() + 10
    while time.time() < deadline and not any(e.changed_parameters for e in events):
        node.set_parameters({"dt": 0.03})
        listener.spin_once(0.1)
    changed = [p for e in events for p in e.changed_parameters]
    assert changed and changed[-1].name == "dt" and changed[-1].value.double_value == 0.03
    assert events[-1].node == "/cartpole/mpc_node"
    listener.destroy()


def test_shutdown_ends_spin(domain_id):
    node = DdsNode("spinner", argv=[])
    thread = threading.Thread(target=node.spin)
    thread.start()
    time.sleep(0.2)
    dds_node.shutdown()
    thread.join(5)
    dds_node._shutdown.clear()
    assert not thread.is_alive()
    node.destroy()
