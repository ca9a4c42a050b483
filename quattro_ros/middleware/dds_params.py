"""The six ``rcl_interfaces`` parameter services, in rmw_cyclonedds' request/reply format.

Each service is a request reader on ``rq/<node>/<service>Request`` and a reply
writer on ``rr/<node>/<service>Reply`` (types
``rcl_interfaces::srv::dds_::X_Request_`` / ``X_Response_``, reliable,
volatile, keep-last 1000), both with USER_DATA
``serviceid=<id>;typehash=<RIHS01>;``. Requests and replies start with
``{uint64 guid, int64 seq}``; the reply echoes the request's.

A reply is held back (up to :data:`REPLY_WAIT_S`) until the requesting
client's reply reader - the reader whose USER_DATA ``clientid=`` equals that
of the request's writer - has matched our reply writer, as rmw_cyclonedds
does, so a client that sends as soon as it has discovered us still gets its
answer.
"""
from __future__ import annotations

import functools
import os
import time

from cyclonedds.core import Policy
from cyclonedds.topic import Topic

from quattro_msgs_py import qos as q
from quattro_msgs_py.dds import message_class, service_classes

from . import params as P

PARAMETER_SERVICES = {
    "describe_parameters": "rcl_interfaces/srv/DescribeParameters",
    "get_parameters": "rcl_interfaces/srv/GetParameters",
    "get_parameter_types": "rcl_interfaces/srv/GetParameterTypes",
    "list_parameters": "rcl_interfaces/srv/ListParameters",
    "set_parameters": "rcl_interfaces/srv/SetParameters",
    "set_parameters_atomically": "rcl_interfaces/srv/SetParametersAtomically",
}
REPLY_WAIT_S = 2.0


def new_endpoint_id() -> str:
    """A unique id for ``serviceid=`` / ``clientid=`` (rmw formats a GUID as dotted hex bytes)."""
    return ".".join(f"{b:x}" for b in os.urandom(16))


def user_data_key(endpoint, key: str) -> str | None:
    """The value of ``key=`` in a discovered endpoint's USER_DATA (``k1=v1;k2=v2;``), or None."""
    if endpoint is None:
        return None
    userdata = endpoint.qos[Policy.Userdata] if endpoint.qos is not None else None
    if userdata is None:
        return None
    for item in userdata.data.decode("utf-8", "replace").split(";"):
        k, _, v = item.partition("=")
        if k.strip() == key:
            return v.strip()
    return None


def wire_topic_names(node_fqn: str, service: str) -> tuple[str, str]:
    """(request topic, reply topic) of ``service`` on ``node_fqn``."""
    base = f"{node_fqn.rstrip('/')}/{service}"
    return f"rq{base}Request", f"rr{base}Reply"


class ParameterServices:
    """Serves a :class:`~quattro_ros.middleware.dds_node.DdsNode`'s parameter store."""

    def __init__(self, node):
        self._node, self._store = node, node._params
        self._pending: list[tuple[float, object, object, str]] = []
        self._Value = message_class("rcl_interfaces/ParameterValue")
        for short, srv in PARAMETER_SERVICES.items():
            Request, Response = service_classes(srv)
            rq, rr = wire_topic_names(node.fully_qualified_name, short)
            extra = f"serviceid={new_endpoint_id()};"
            writer = node._make_writer(rr, srv, Topic(node._dp, rr, Response), q.SERVICES, extra)
            handler = getattr(self, "_" + short)
            sub = node._make_reader(rq, srv, Topic(node._dp, rq, Request), q.SERVICES, None, extra)
            sub.callback = functools.partial(self._on_request, sub.reader, writer, Response, handler)

    # ------------------------------------------------------------ dispatch
    def _on_request(self, reader, writer, Response, handler, request) -> None:
        reply = Response(guid=request.guid, seq=request.seq)
        handler(request, reply)
        client = None
        try:
            client = user_data_key(reader.get_matched_publication_data(request.sample_info.publication_handle),
                                   "clientid")
        except Exception:  # the writer may already be gone; then nobody waits for the reply either
            pass
        if client and not self._client_reader_matched(writer, client):
            if not self._pending:
                self._node._idle_hooks.append(self._flush)
            self._pending.append((time.monotonic() + REPLY_WAIT_S, writer, reply, client))
        else:
            writer.write(reply)

    @staticmethod
    def _client_reader_matched(writer, client: str) -> bool:
        for handle in writer.get_matched_subscriptions():
            try:
                if user_data_key(writer.get_matched_subscription_data(handle), "clientid") == client:
                    return True
            except Exception:
                continue
        return False

    def _flush(self) -> bool:
        now, keep = time.monotonic(), []
        for deadline, writer, reply, client in self._pending:
            if self._client_reader_matched(writer, client):
                writer.write(reply)
            elif now < deadline:
                keep.append((deadline, writer, reply, client))
            else:
                self._node.get_logger().warning(f"dropped a parameter-service reply: client {client} never "
                                                f"matched its reply reader within {REPLY_WAIT_S} s")
        self._pending = keep
        return bool(keep)

    # ------------------------------------------------------------ the six services
    def _list_parameters(self, request, reply) -> None:
        names = [n for n in self._store.names() if P.list_matches(n, list(request.prefixes), int(request.depth))]
        reply.result.names = names
        reply.result.prefixes = sorted({n.rsplit(".", 1)[0] for n in names if "." in n})

    def _get_parameters(self, request, reply) -> None:
        values = []
        for name in request.names:
            if self._store.has(name):
                p = self._store.describe(name)
                values.append(P.to_parameter_value(self._Value, p.value, p.type))
            else:
                values.append(self._Value())
        reply.values = values

    def _get_parameter_types(self, request, reply) -> None:
        reply.types = [self._store.describe(n).type if self._store.has(n) else P.NOT_SET for n in request.names]

    def _set_one(self, values: dict):
        Result = message_class("rcl_interfaces/SetParametersResult")
        if any(v is None for v in values.values()):
            return Result(successful=False, reason="undeclaring parameters (type NOT_SET) is not supported")
        try:
            ok, reason = self._store.set(values)
        except Exception as exc:   # a failing on-set callback must not take the service down
            ok, reason = False, f"on-set callback raised {type(exc).__name__}: {exc}"
        return Result(successful=ok, reason=reason)

    def _decode(self, parameters) -> dict:
        return {p.name: P.from_parameter_value(p.value) for p in parameters}

    def _set_parameters(self, request, reply) -> None:
        reply.results = [self._set_one({p.name: P.from_parameter_value(p.value)}) for p in request.parameters]

    def _set_parameters_atomically(self, request, reply) -> None:
        reply.result = self._set_one(self._decode(request.parameters))

    def _describe_parameters(self, request, reply) -> None:
        Descriptor = message_class("rcl_interfaces/ParameterDescriptor")
        ranges = (message_class("rcl_interfaces/FloatingPointRange"), message_class("rcl_interfaces/IntegerRange"))
        out = []
        for name in request.names:
            if self._store.has(name):
                out.append(P.fill_descriptor(Descriptor(), self._store.describe(name), ranges))
            else:
                out.append(Descriptor(name=name, type=P.NOT_SET))
        reply.descriptors = out
