"""An independent reader of the graph's wire format: its own IDL structs with the standard
ROS 2 type names and common_interfaces layouts, its own loopback config. Shares no code with
the package (no quattro imports) and runs as its own process:

    python wire_idl.py DOMAIN_ID NAMESPACE COUNT TIMEOUT   -> one JSON object on stdout
"""
import time
from dataclasses import dataclass, field

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.idl import IdlStruct, annotations as annotate, types as t
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

CONFIG = """<CycloneDDS><Domain id="any"><General><Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>
<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>
<MaxAutoParticipantIndex>31</MaxAutoParticipantIndex><Peers><Peer address="127.0.0.1"/></Peers></Discovery>
</Domain></CycloneDDS>"""


@annotate.final
@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32 = 0
    nanosec: t.uint32 = 0


@annotate.final
@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@annotate.final
@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header = field(default_factory=Header)
    name: t.sequence[str] = field(default_factory=list)
    position: t.sequence[t.float64] = field(default_factory=list)
    velocity: t.sequence[t.float64] = field(default_factory=list)
    effort: t.sequence[t.float64] = field(default_factory=list)


@annotate.final
@dataclass
class MultiArrayDimension(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayDimension_"):
    label: str = ""
    size: t.uint32 = 0
    stride: t.uint32 = 0


@annotate.final
@dataclass
class MultiArrayLayout(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayLayout_"):
    dim: t.sequence[MultiArrayDimension] = field(default_factory=list)
    data_offset: t.uint32 = 0


@annotate.final
@dataclass
class Float64MultiArray(IdlStruct, typename="std_msgs::msg::dds_::Float64MultiArray_"):
    layout: MultiArrayLayout = field(default_factory=MultiArrayLayout)
    data: t.sequence[t.float64] = field(default_factory=list)


def read_samples(domain_id: int, namespace: str, count: int, timeout: float):
    """Up to ``count`` samples each of ``<ns>/state`` and ``<ns>/command`` (ROS topic rt/<name>)."""
    domain = Domain(domain_id, CONFIG)
    dp = DomainParticipant(domain_id)
    qos = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.History.KeepLast(100))
    rs = rc = None
    try:
        rs = DataReader(dp, Topic(dp, f"rt{namespace}/state", JointState), qos=qos)
        rc = DataReader(dp, Topic(dp, f"rt{namespace}/command", Float64MultiArray), qos=qos)
        states, commands = [], []
        deadline = time.monotonic() + timeout
        while (len(states) < count or len(commands) < count) and time.monotonic() < deadline:
            states += [s for s in rs.take(N=100) if s.sample_info.valid_data]
            commands += [c for c in rc.take(N=100) if c.sample_info.valid_data]
            time.sleep(0.01)
        return states, commands
    finally:
        del rs, rc, dp, domain


def main(argv) -> int:
    import json
    domain_id, namespace, count, timeout = int(argv[1]), argv[2], int(argv[3]), float(argv[4])
    states, commands = read_samples(domain_id, namespace, count, timeout)
    print(json.dumps({
        "states": [{"stamp": [s.header.stamp.sec, s.header.stamp.nanosec], "frame_id": s.header.frame_id,
                    "name": list(s.name), "position": list(s.position), "velocity": list(s.velocity),
                    "effort": list(s.effort)} for s in states],
        "commands": [{"dim": [[d.label, d.size, d.stride] for d in c.layout.dim],
                      "data_offset": c.layout.data_offset, "data": list(c.data)} for c in commands]}))
    return 0


if __name__ == "__main__":
    import sys
    raise SystemExit(main(sys.argv))
