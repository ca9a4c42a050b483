"""Every endpoint the DDS middleware creates carries USER_DATA ``typehash=RIHS01_<64 hex>;``, read back
through Cyclone DDS's built-in topics and parsed as rmw_cyclonedds_cpp parses it (Jazzy): an endpoint
without it makes a real ROS 2 tool log "Failed to parse type hash ... from USER_DATA '(null)'"."""
import re
import time

import pytest

pytest.importorskip("cyclonedds")

from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication, BuiltinTopicDcpsSubscription  # noqa: E402
from cyclonedds.core import Policy  # noqa: E402

from quattro_msgs_py import qos, topics  # noqa: E402
from quattro_ros.middleware.dds_domain import delete_entity, participant  # noqa: E402
from quattro_ros.middleware.dds_node import DdsNode  # noqa: E402
from quattro_ros.middleware.param_client import ParameterClient  # noqa: E402

RIHS01 = re.compile(r"RIHS01_[0-9a-f]{64}")
KEY_VALUE = re.compile(r"([A-Za-z0-9]+)=([^;]+)")


def rmw_key_values(data: bytes) -> dict[str, str]:
    """rmw's ``parse_key_value``: ``key=value;`` items with alphanumeric keys and non-empty values; empty
    or malformed USER_DATA gives nothing (and rmw_dds_common then fails to parse a type hash from empty)."""
    items = data.rstrip(b"\0").decode("ascii", "replace").split(";")
    if items and items[-1] == "":
        items.pop()
    pairs = [KEY_VALUE.fullmatch(item) for item in items]
    return {m.group(1): m.group(2) for m in pairs} if pairs and all(pairs) else {}


def test_rmw_key_values_parses_as_rmw_does():
    assert rmw_key_values(b"serviceid=1.2.3;typehash=RIHS01_ab;") == {"serviceid": "1.2.3", "typehash": "RIHS01_ab"}
    assert rmw_key_values(b"typehash=RIHS01_ab") == {"typehash": "RIHS01_ab"}
    assert rmw_key_values(b"") == {} and rmw_key_values(b"typehash=;") == {} and rmw_key_values(b"a b=c;") == {}


# One endpoint of each kind of creation site: topics, /clock, parameter events and services, the graph,
# and the parameter client's request writer.
EXPECTED = {("writer", "rt/cartpole/state"), ("reader", "rt/cartpole/command"), ("reader", "rt/clock"),
            ("writer", "rt/parameter_events"), ("writer", "ros_discovery_info"), ("reader", "ros_discovery_info"),
            ("reader", "rq/cartpole/sim_node/get_parametersRequest"),
            ("writer", "rq/cartpole/sim_node/get_parametersRequest")}


def endpoints_of(probe, participant_keys, wait_s: float = 30.0) -> list[tuple[str, str, bytes]]:
    """(kind, topic, USER_DATA) of every endpoint of those participants, once EXPECTED are all there."""
    readers = {"writer": BuiltinDataReader(probe, BuiltinTopicDcpsPublication),
               "reader": BuiltinDataReader(probe, BuiltinTopicDcpsSubscription)}
    seen: dict = {}
    deadline = time.monotonic() + wait_s
    while True:
        for kind, reader in readers.items():
            for s in reader.read(N=256):
                if s.participant_key in participant_keys:
                    userdata = s.qos[Policy.Userdata] if s.qos is not None else None
                    seen[s.key] = (kind, s.topic_name, userdata.data if userdata is not None else b"")
        if EXPECTED <= {(kind, topic) for kind, topic, _ in seen.values()} or time.monotonic() >= deadline:
            return sorted(seen.values())
        time.sleep(0.05)


def test_every_endpoint_carries_a_type_hash(domain_id):
    node = DdsNode("sim_node", namespace="/cartpole", argv=["--ros-args", "-p", "use_sim_time:=true"])
    state_pub = node.create_publisher(topics.JOINT_STATE, topics.STATE, qos.STATE)   # noqa: F841 - kept alive
    node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.COMMAND, lambda m: None, qos.COMMAND)
    node.graph()                                  # the ros_discovery_info reader (sim_node's wait_for_nodes)
    client = ParameterClient("/cartpole/sim_node", domain_id)
    probe = participant(domain_id)
    try:
        endpoints = endpoints_of(probe, {node._dp.guid, client._dp.guid})
    finally:
        delete_entity(probe)
        client.close()
        node.destroy()
    assert EXPECTED <= {(kind, topic) for kind, topic, _ in endpoints}
    bad = [(kind, topic, data) for kind, topic, data in endpoints
           if not RIHS01.fullmatch(rmw_key_values(data).get("typehash", ""))]
    assert not bad, f"endpoints without a well-formed typehash in USER_DATA: {bad}"
