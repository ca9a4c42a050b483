"""A parameter client over DDS: list, get, set and describe a node's parameters.

Talks the rmw_cyclonedds request/reply wire format to the node's
``rcl_interfaces`` parameter services, so it works against our DDS nodes and
against real rclpy nodes on rmw_cyclonedds alike::

    quattro param list /cartpole/mpc_node
    quattro param get /cartpole/mpc_node horizon
    quattro param set /cartpole/mpc_node solver ilqr_tf
    quattro param describe /cartpole/mpc_node dt

The command line (``--domain-id``, ``--timeout``, exit statuses) is
``quattro_ros.cli.param``.
"""
from __future__ import annotations

import time

from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from quattro_msgs_py import qos as q
from quattro_msgs_py.dds import message_class, service_classes
from quattro_msgs_py.type_hash import user_data

from quattro_ros.middleware import params as P
from quattro_ros.middleware.dds_graph import GraphView
from quattro_ros.middleware.dds_domain import delete_entity as _delete_entity, domain_id_from_env, participant
from quattro_ros.middleware.dds_qos import dds_qos
from quattro_ros.middleware.dds_params import PARAMETER_SERVICES, new_endpoint_id, wire_topic_names
from quattro_ros.middleware.ros_args import parse_value


class NodeNotFound(RuntimeError):
    pass


class ParameterClient:
    """Client of one node's parameter services (``call(service, **request fields)``)."""

    def __init__(self, node: str, domain_id: int | None = None, services=("list_parameters", "get_parameters",
                                                                          "set_parameters", "describe_parameters")):
        self.node = node if node.startswith("/") else "/" + node
        self.domain_id = domain_id_from_env(domain_id)
        self._dp = participant(self.domain_id)
        self._endpoints = {}
        self._seq = 0
        for short in services:
            srv = PARAMETER_SERVICES[short]
            Request, Response = service_classes(srv)
            rq, rr = wire_topic_names(self.node, short)
            extra = f"clientid={new_endpoint_id()};"
            writer = DataWriter(self._dp, Topic(self._dp, rq, Request), qos=dds_qos(q.SERVICES, user_data(srv, extra)))
            reader = DataReader(self._dp, Topic(self._dp, rr, Response), qos=dds_qos(q.SERVICES, user_data(srv, extra)))
            waitset = WaitSet(self._dp)
            waitset.attach(ReadCondition(reader, SampleState.Any | ViewState.Any | InstanceState.Any))
            guid = writer.get_instance_handle() & 0xFFFF_FFFF_FFFF_FFFF
            self._endpoints[short] = (Request, writer, reader, waitset, guid)

    def wait_for_services(self, timeout: float) -> bool:
        """True once every request writer and reply reader has matched the node's endpoints."""
        deadline = time.monotonic() + timeout
        while True:
            if all(w.get_matched_subscriptions() and r.get_matched_publications()
                   for _, w, r, _, _ in self._endpoints.values()):
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.02)

    def call(self, service: str, timeout: float = 5.0, **fields):
        Request, writer, reader, waitset, guid = self._endpoints[service]
        self._seq += 1
        writer.write(Request(guid=guid, seq=self._seq, **fields))
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            waitset.wait(duration(seconds=max(0.0, deadline - time.monotonic())))
            for reply in reader.take(N=64):
                if getattr(reply, "sample_info", None) is None or not reply.sample_info.valid_data:
                    continue
                if reply.guid == guid and reply.seq == self._seq:
                    return reply
        raise TimeoutError(f"{self.node}/{service} did not reply within {timeout} s")

    def close(self) -> None:
        _delete_entity(self._dp)

    # ------------------------------------------------------------ conveniences
    def list(self, timeout: float = 5.0) -> list[str]:
        return list(self.call("list_parameters", timeout, prefixes=[], depth=0).result.names)

    def get(self, name: str, timeout: float = 5.0):
        """The value, or None if the node has no such parameter."""
        return P.from_parameter_value(self.call("get_parameters", timeout, names=[name]).values[0])

    def set(self, name: str, value, timeout: float = 5.0) -> tuple[bool, str]:
        Param, Value = message_class("rcl_interfaces/Parameter"), message_class("rcl_interfaces/ParameterValue")
        param = Param(name=name, value=P.to_parameter_value(Value, value))
        result = self.call("set_parameters", timeout, parameters=[param]).results[0]
        return bool(result.successful), str(result.reason)

    def describe(self, name: str, timeout: float = 5.0):
        return self.call("describe_parameters", timeout, names=[name]).descriptors[0]


def visible_nodes(domain_id: int | None = None, wait_s: float = 0.3) -> list[str]:
    """Fully qualified names announced on ``ros_discovery_info`` (transient-local, so this sees everyone)."""
    dp = participant(domain_id)
    try:
        graph = GraphView(dp)
        time.sleep(wait_s)
        return graph.node_names()
    finally:
        _delete_entity(dp)
