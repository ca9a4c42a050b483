"""What the DDS middleware puts on the wire, read by a plain cyclonedds subscriber that shares no code
with the package: its own IDL structs (ROS 2 type names and common_interfaces layouts), its own
loopback configuration. The middleware side runs in a child process."""
import importlib.util
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

cyclonedds = pytest.importorskip("cyclonedds")

from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication, BuiltinTopicDcpsSubscription  # noqa: E402
from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import Domain, DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct, annotations as annotate, types as t  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

# The independent structs and loopback config live beside the graph's wire test (test/graph/wire_idl.py,
# which also runs as a standalone reader); loaded by path, so neither test imports the package.
_spec = importlib.util.spec_from_file_location("wire_idl", Path(__file__).resolve().parents[1] / "graph" / "wire_idl.py")
wire_idl = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(wire_idl)
CONFIG, Time, Header, JointState = wire_idl.CONFIG, wire_idl.Time, wire_idl.Header, wire_idl.JointState
MultiArrayDimension, MultiArrayLayout = wire_idl.MultiArrayDimension, wire_idl.MultiArrayLayout
Float64MultiArray = wire_idl.Float64MultiArray


@annotate.final
@dataclass
class Gid(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    data: t.array[t.uint8, 16] = field(default_factory=lambda: [0] * 16)


@annotate.final
@dataclass
class NodeEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    node_namespace: t.bounded_str[256] = ""
    node_name: t.bounded_str[256] = ""
    reader_gid_seq: t.sequence[Gid] = field(default_factory=list)
    writer_gid_seq: t.sequence[Gid] = field(default_factory=list)


@annotate.final
@dataclass
class ParticipantEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"):
    gid: Gid = field(default_factory=Gid)
    node_entities_info_seq: t.sequence[NodeEntitiesInfo] = field(default_factory=list)


MIDDLEWARE_SIDE = """
    import time
    from quattro_msgs_py import conversions as cv, qos, topics
    from quattro_ros.middleware.dds_node import DdsNode
    node = DdsNode("sim_node", namespace="/cartpole", argv=[])
    state = node.create_publisher(topics.JOINT_STATE, topics.STATE, qos.STATE)
    command = node.create_publisher(topics.FLOAT64_MULTI_ARRAY, topics.MPC_COMMAND, qos.COMMAND)
    node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.COMMAND, lambda m: None, qos.COMMAND)
    print("READY", flush=True)
    deadline = time.monotonic() + 300          # the test kills it when done; this bounds a lost test
    while time.monotonic() < deadline:
        state.publish(cv.cartpole_to_joint_state(node.types, [0.5, -1.5, 0.25, 2.0], stamp=12.5))
        command.publish(cv.command_to_msg(node.types, [3.0, -4.0], "thrust"))
        node.spin_once(0.02)
"""

JOINT_STATE_HASH = "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"


# Each wait bounds a failure only; they count from the child's READY (its start takes seconds more under load).
WAIT_S = 60.0


def _take_one(reader, wait_s=WAIT_S, accept=lambda sample: True):
    """The first valid sample ``accept`` takes, within ``wait_s``; else None."""
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        for sample in reader.take(N=10):
            if getattr(sample, "sample_info", None) is not None and sample.sample_info.valid_data \
                    and accept(sample):
                return sample
        time.sleep(0.02)
    return None


def _endpoints_once_discovered(reader, topic_names, wait_s=WAIT_S) -> dict:
    """{topic name: endpoint} from a built-in reader, once every one of ``topic_names`` is there (or the
    wait is over): discovery of a participant's endpoints completes at its own pace, not with its data."""
    deadline = time.monotonic() + wait_s
    while True:
        endpoints = {e.topic_name: e for e in reader.read(N=500)}
        if set(topic_names) <= set(endpoints) or time.monotonic() >= deadline:
            return endpoints
        time.sleep(0.05)


@pytest.fixture
def raw_participant(domain_id, monkeypatch):
    monkeypatch.delenv("CYCLONEDDS_URI", raising=False)
    domain = Domain(domain_id, CONFIG)
    dp = DomainParticipant(domain_id)
    yield dp
    del dp, domain


SERVICES = ("list_parameters", "get_parameters", "set_parameters", "set_parameters_atomically",
            "describe_parameters", "get_parameter_types")


def test_independent_subscriber_decodes_our_messages(raw_participant, python_process):
    dp = raw_participant
    reliable = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.History.KeepLast(10))
    js_reader = DataReader(dp, Topic(dp, "rt/cartpole/state", JointState), qos=reliable)
    cmd_reader = DataReader(dp, Topic(dp, "rt/cartpole/mpc/command", Float64MultiArray), qos=reliable)
    info_reader = DataReader(dp, Topic(dp, "ros_discovery_info", ParticipantEntitiesInfo),
                             qos=Qos(Policy.Reliability.Reliable(duration(milliseconds=100)),
                                     Policy.Durability.TransientLocal, Policy.History.KeepLast(1)))
    pubs = BuiltinDataReader(dp, BuiltinTopicDcpsPublication)
    subs = BuiltinDataReader(dp, BuiltinTopicDcpsSubscription)
    proc = python_process(MIDDLEWARE_SIDE, ready=True)

    js = _take_one(js_reader)
    assert js is not None, f"no JointState in {WAIT_S:g} s; child exit code {proc.poll()}"
    assert js.name == ["cart_slider", "pole_hinge"]
    assert js.position == [0.5, 0.25] and js.velocity == [-1.5, 2.0] and js.effort == []
    assert (js.header.stamp.sec, js.header.stamp.nanosec) == (12, 500_000_000)

    cmd = _take_one(cmd_reader)
    assert cmd is not None and cmd.data == [3.0, -4.0]
    assert [(d.label, d.size, d.stride) for d in cmd.layout.dim] == [("thrust", 2, 2)]
    assert cmd.layout.data_offset == 0

    # every endpoint carries its RIHS01 type hash in USER_DATA
    endpoints = _endpoints_once_discovered(pubs, ["rt/cartpole/state", "rr/cartpole/sim_node/get_parametersReply"])
    state_ep = endpoints["rt/cartpole/state"]
    assert state_ep.type_name == "sensor_msgs::msg::dds_::JointState_"
    assert f"typehash={JOINT_STATE_HASH};".encode() in state_ep.qos[Policy.Userdata].data
    assert isinstance(state_ep.qos[Policy.Reliability], Policy.Reliability.Reliable)
    reply_ep = endpoints["rr/cartpole/sim_node/get_parametersReply"]
    assert reply_ep.type_name == "rcl_interfaces::srv::dds_::GetParameters_Response_"
    assert reply_ep.qos[Policy.Userdata].data.startswith(b"serviceid=")
    subs_by_topic = _endpoints_once_discovered(
        subs, ["rt/cartpole/command"] + [f"rq/cartpole/sim_node/{srv}Request" for srv in SERVICES])
    for srv in SERVICES:
        assert f"rq/cartpole/sim_node/{srv}Request" in subs_by_topic

    # the node announcement names the node and lists its endpoints' GUIDs (the latest announcement: the
    # node announces itself again as it creates endpoints, and READY came after the last of them)
    def complete(sample):
        gids = {bytes(g.data) for n in sample.node_entities_info_seq for g in n.writer_gid_seq}
        return state_ep.key.bytes in gids and reply_ep.key.bytes in gids
    info = _take_one(info_reader, accept=complete)
    assert info is not None, "no announcement of the node with its writers"
    (node,) = info.node_entities_info_seq
    assert (node.node_namespace, node.node_name) == ("/cartpole", "sim_node")
    writer_gids = {bytes(g.data) for g in node.writer_gid_seq}
    reader_gids = {bytes(g.data) for g in node.reader_gid_seq}
    assert state_ep.key.bytes in writer_gids and reply_ep.key.bytes in writer_gids
    assert subs_by_topic["rt/cartpole/command"].key.bytes in reader_gids
    assert subs_by_topic["rq/cartpole/sim_node/get_parametersRequest"].key.bytes in reader_gids
    assert bytes(info.gid.data) == state_ep.participant_key.bytes
