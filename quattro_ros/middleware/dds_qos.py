"""``dds_qos``: a ``quattro_msgs_py.qos`` profile as Cyclone DDS QoS.

A module of its own: the DDS node, the graph view it holds and the parameter client all make
readers and writers with it.
"""
from __future__ import annotations

from cyclonedds.core import Policy, Qos
from cyclonedds.util import duration

from quattro_msgs_py import qos as q


def dds_qos(profile: q.QoS, userdata: bytes | None = None) -> Qos:
    """Our QoS profile -> Cyclone Qos, the policies rmw_cyclonedds sets for the same ROS profile."""
    policies = [
        Policy.Reliability.Reliable(duration(milliseconds=100)) if profile.reliability == q.RELIABLE
        else Policy.Reliability.BestEffort,
        Policy.Durability.TransientLocal if profile.durability == q.TRANSIENT_LOCAL else Policy.Durability.Volatile,
        Policy.History.KeepLast(int(profile.depth)),
        Policy.WriterDataLifecycle(autodispose=False),
    ]
    if userdata is not None:
        policies.append(Policy.Userdata(userdata))
    return Qos(*policies)
