"""The Cyclone DDS middleware: a ROS 2 node without ROS, speaking rmw_cyclonedds' wire format.

- topics ``rt/<fully qualified name>``, ROS 2 DDS type names, final structs
  (:mod:`quattro_msgs_py.dds`), QoS mapped as rmw_cyclonedds does;
- USER_DATA ``typehash=RIHS01_...;`` on every endpoint;
- the node announced on ``ros_discovery_info`` (again after each new endpoint);
- the six ``rcl_interfaces`` parameter services (:mod:`.dds_params`) and
  ``/parameter_events``;
- ``use_sim_time``: a best-effort ``/clock`` subscription drives ``now()``
  and the timers.

Everything is dispatched from :meth:`DdsNode.spin` / :meth:`DdsNode.spin_once`
in the calling thread, one callback at a time: a WaitSet holds one
ReadCondition per reader plus a guard condition, and its timeout is the next
timer deadline.
"""
from __future__ import annotations

import logging
import sys
import threading
import time

from cyclonedds.core import GuardCondition, InstanceState, ReadCondition, SampleState, ViewState, WaitSet
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from quattro_msgs_py import conversions, qos as q, topics
from quattro_msgs_py.dds import message_class, types as dds_types
from quattro_msgs_py.type_hash import user_data

from . import dds_graph, ros_args
from .dds_domain import delete_entity as _delete_entity, participant
from .dds_qos import dds_qos
from .logs import node_logger
from .params import ParameterStore, to_parameter_value

_shutdown = threading.Event()
_nodes: "set[DdsNode]" = set()


def wake_all() -> None:
    for node in list(_nodes):
        node._guard.set(True)


def shutdown() -> None:
    """Make every ``spin()`` in this process return."""
    _shutdown.set()
    wake_all()


def ok() -> bool:
    return not _shutdown.is_set()


class Publisher:
    def __init__(self, node: "DdsNode", writer: DataWriter, topic_name: str, type_key: str):
        self._node, self._writer, self.topic_name, self.type_key = node, writer, topic_name, type_key

    def publish(self, msg) -> None:
        self._writer.write(msg)

    def get_subscription_count(self) -> int:
        return len(self._writer.get_matched_subscriptions())

    def subscriber_nodes(self) -> set[str]:
        """Fully qualified names of the ROS nodes whose readers match this writer."""
        gids = [self._writer.get_matched_subscription_data(h).key.bytes
                for h in self._writer.get_matched_subscriptions()]
        return self._node.graph().reader_nodes(gids)


class Subscription:
    def __init__(self, reader: DataReader, condition: ReadCondition, callback, topic_name: str, type_key: str,
                 with_source_time: bool = False):
        self.reader, self.condition, self.callback = reader, condition, callback
        self.topic_name, self.type_key, self.with_source_time = topic_name, type_key, with_source_time

    def deliver(self, sample) -> None:
        if self.with_source_time:
            self.callback(sample, sample.sample_info.source_timestamp * 1e-9)
        else:
            self.callback(sample)

    def get_publisher_count(self) -> int:
        return len(self.reader.get_matched_publications())


class Timer:
    """Periodic callback on the node's clock (ROS time when ``use_sim_time`` is on)."""

    def __init__(self, node: "DdsNode", period_s: float, callback):
        if not period_s > 0:
            raise ValueError(f"timer period must be > 0 s, got {period_s}")
        self._node, self.period, self.callback = node, float(period_s), callback
        self.cancelled = False
        self.reset()

    def reset(self) -> None:
        self._next = self._node._timer_clock() + self.period

    def cancel(self) -> None:
        self.cancelled = True

    def _due(self, now: float) -> bool:
        if now < self._next - 2 * self.period:      # clock jumped back (sim reset): start over
            self._next = now + self.period
        return now >= self._next

    def _advance(self, now: float) -> None:
        self._next += self.period
        if self._next <= now:                        # fell behind by more than a period: skip, do not burst
            self._next = now + self.period


class DdsNode:
    """See :mod:`quattro_ros.middleware` for the API; this is its Cyclone DDS implementation."""

    backend = "dds"

    def __init__(self, name: str, namespace: str | None = None, argv=None, domain_id: int | None = None):
        args = ros_args.parse_ros_args(sys.argv[1:] if argv is None else argv)
        self.name = args.node_name or name
        ns = args.namespace or namespace or "/"
        self.namespace = "/" + ns.strip("/") if ns.strip("/") else "/"
        self.fully_qualified_name = ros_args.resolve_name(self.name, self.namespace, self.name) \
            if self.namespace == "/" else f"{self.namespace}/{self.name}"
        ros_args.resolve_name(self.fully_qualified_name, "/", self.name)   # validates the name
        self.argv = args.user_args
        self.types = dds_types
        self._remaps = ros_args.topic_remaps(args, self.name)
        self._logger = node_logger(self.fully_qualified_name, args.log_level)
        self._params = ParameterStore(ros_args.parameter_overrides(args, self.fully_qualified_name))

        self._dp = participant(domain_id)
        self._waitset = WaitSet(self._dp)
        self._guard = GuardCondition(self._dp)
        self._waitset.attach(self._guard)
        self._topics: dict[str, Topic] = {}
        self._subs: list[Subscription] = []
        self._timers: list[Timer] = []
        self._idle_hooks = []      # callables run each spin iteration; return True while they need polling
        self._reader_gids: list[bytes] = []
        self._writer_gids: list[bytes] = []
        self._sim_time: float | None = None
        self._clock_sub: Subscription | None = None
        self._destroyed = False

        self._info_topic = Topic(self._dp, dds_graph.TOPIC, message_class(dds_graph.TYPE))
        self._graph: dds_graph.GraphView | None = None
        self._info_writer = DataWriter(self._dp, self._info_topic,
                                       qos=dds_qos(q.DISCOVERY_INFO, user_data(dds_graph.TYPE)))
        self._announce_held = True   # one announcement at the end of construction, not one per service endpoint
        self._param_events = self.create_publisher("rcl_interfaces/ParameterEvent", topics.PARAMETER_EVENTS,
                                                   q.PARAMETER_EVENTS)
        self._params.on_change = self._on_parameters_changed
        from .dds_params import ParameterServices
        self._param_services = ParameterServices(self)
        self.declare_parameter("use_sim_time", False, "follow /clock instead of the system clock")
        self._apply_use_sim_time(self._params.get("use_sim_time"))
        self._announce_held = False
        self._announce()
        _nodes.add(self)

    # ------------------------------------------------------------ graph
    def resolve_topic_name(self, topic: str) -> str:
        return ros_args.resolve_name(topic, self.namespace, self.name, self._remaps)

    def graph(self) -> "dds_graph.GraphView":
        """The graph as ``ros_discovery_info`` tells it (made on first use: most nodes never ask)."""
        if self._graph is None:
            self._graph = dds_graph.GraphView(self._dp, self._info_topic)
        return self._graph

    def _topic(self, dds_name: str, type_key: str) -> Topic:
        if dds_name not in self._topics:
            self._topics[dds_name] = Topic(self._dp, dds_name, message_class(type_key))
        return self._topics[dds_name]

    def _make_writer(self, dds_name: str, type_key: str, topic: Topic | None, profile: q.QoS, extra="") -> DataWriter:
        topic = topic or self._topic(dds_name, type_key)
        writer = DataWriter(self._dp, topic, qos=dds_qos(profile, user_data(type_key, extra)))
        self._writer_gids.append(writer.guid.bytes)
        self._announce()
        return writer

    def _make_reader(self, dds_name: str, type_key: str, topic: Topic | None, profile: q.QoS, callback,
                     extra="", with_source_time: bool = False) -> Subscription:
        topic = topic or self._topic(dds_name, type_key)
        reader = DataReader(self._dp, topic, qos=dds_qos(profile, user_data(type_key, extra)))
        condition = ReadCondition(reader, SampleState.Any | ViewState.Any | InstanceState.Any)
        self._waitset.attach(condition)
        sub = Subscription(reader, condition, callback, dds_name, type_key, with_source_time)
        self._subs.append(sub)
        self._reader_gids.append(reader.guid.bytes)
        self._announce()
        return sub

    def _announce(self) -> None:
        if self._announce_held:
            return
        Info = message_class(dds_graph.TYPE)
        Gid = message_class("rmw_dds_common/Gid")
        Node = message_class("rmw_dds_common/NodeEntitiesInfo")
        node = Node(node_namespace=self.namespace, node_name=self.name,
                    reader_gid_seq=[Gid(data=list(g)) for g in self._reader_gids],
                    writer_gid_seq=[Gid(data=list(g)) for g in self._writer_gids])
        self._info_writer.write(Info(gid=Gid(data=list(self._dp.guid.bytes)), node_entities_info_seq=[node]))

    # ------------------------------------------------------------ public API
    def create_publisher(self, type_key: str, topic: str, qos=None) -> Publisher:
        name = self.resolve_topic_name(topic)
        writer = self._make_writer("rt" + name, type_key, None, q.as_qos(qos))
        return Publisher(self, writer, name, type_key)

    def create_subscription(self, type_key: str, topic: str, callback, qos=None,
                            with_source_time: bool = False) -> Subscription:
        name = self.resolve_topic_name(topic)
        return self._make_reader("rt" + name, type_key, None, q.as_qos(qos), callback,
                                 with_source_time=with_source_time)

    def create_timer(self, period_s: float, callback) -> Timer:
        timer = Timer(self, period_s, callback)
        self._timers.append(timer)
        self._guard.set(True)
        return timer

    def declare_parameter(self, name: str, default, description: str = "", read_only: bool = False,
                          choices=None, value_range=None):
        value = self._params.declare(name, default, description, read_only, choices, value_range)
        self._publish_parameter_event([self._params.describe(name)], new=True)
        return value

    def get_parameter(self, name: str):
        return self._params.get(name)

    def has_parameter(self, name: str) -> bool:
        return self._params.has(name)

    def set_parameters(self, values: dict) -> tuple[bool, str]:
        """Set parameters from inside the node (same checks and callbacks as a remote set)."""
        return self._params.set(values)

    def add_on_set_parameters_callback(self, callback) -> None:
        self._params.add_callback(callback)

    def add_post_set_parameters_callback(self, callback) -> None:
        self._params.add_post_set_callback(callback)

    def get_logger(self) -> logging.Logger:
        return self._logger

    def now(self) -> float:
        """Seconds: ``/clock`` time with ``use_sim_time`` (0.0 before the first message), else wall time."""
        return self._clock_now()

    def spin(self) -> None:
        """Dispatch callbacks until :func:`shutdown` (or Ctrl-C)."""
        try:
            while ok() and not self._destroyed:
                self.spin_once(1.0)
        except KeyboardInterrupt:
            pass

    def spin_once(self, timeout_s: float | None = None) -> int:
        """Wait up to ``timeout_s`` (None: forever) for work, run everything ready; returns callbacks run."""
        if self._destroyed:
            raise RuntimeError(f"node {self.fully_qualified_name} is destroyed")
        wait = float("inf") if timeout_s is None else max(0.0, timeout_s)
        now = self._timer_clock()
        if self._sim_time is None and self._clock_sub is None:
            for timer in self._timers:
                if not timer.cancelled:
                    wait = min(wait, max(0.0, timer._next - now))
        if self._idle_hooks:
            wait = min(wait, 0.005)
        self._waitset.wait(duration(seconds=min(wait, 3600.0)) if wait > 0 else 0)
        self._guard.set(False)
        count = 0
        for sub in list(self._subs):
            if sub.condition.triggered:
                for sample in sub.reader.take(N=256):
                    if getattr(sample, "sample_info", None) is not None and sample.sample_info.valid_data:
                        sub.deliver(sample)
                        count += 1
        now = self._timer_clock()
        for timer in list(self._timers):
            if not timer.cancelled and self._timers_running() and timer._due(now):
                timer._advance(now)
                timer.callback()
                count += 1
        self._timers = [t for t in self._timers if not t.cancelled]
        self._idle_hooks = [hook for hook in self._idle_hooks if hook()]
        return count

    def destroy(self) -> None:
        if self._destroyed:
            return
        self._destroyed = True
        _nodes.discard(self)
        _delete_entity(self._dp)

    # ------------------------------------------------------------ internals
    def _timers_running(self) -> bool:
        return self._clock_sub is None or self._sim_time is not None

    def _timer_clock(self) -> float:
        """What timers count in: ROS time with use_sim_time, else the monotonic clock (immune to NTP steps)."""
        return self._clock_now() if self._clock_sub is not None else time.monotonic()

    def _clock_now(self) -> float:
        if self._clock_sub is not None:
            return self._sim_time if self._sim_time is not None else 0.0
        return time.time()

    def _on_clock(self, msg) -> None:
        first = self._sim_time is None
        self._sim_time = conversions.clock_seconds(msg)
        if first:   # ROS time starts now: count timer periods from here, not from zero
            for timer in self._timers:
                timer.reset()

    def _apply_use_sim_time(self, enabled: bool) -> None:
        if enabled and self._clock_sub is None:
            self._clock_sub = self.create_subscription(topics.CLOCK_TYPE, topics.CLOCK, self._on_clock, q.CLOCK_SUB)
        elif not enabled and self._clock_sub is not None:
            sub, self._clock_sub, self._sim_time = self._clock_sub, None, None
            self._subs.remove(sub)
            self._waitset.detach(sub.condition)
            self._reader_gids.remove(sub.reader.guid.bytes)
            _delete_entity(sub.reader)
            self._announce()
        for timer in self._timers:
            timer.reset()

    def _on_parameters_changed(self, params) -> None:
        for p in params:
            if p.name == "use_sim_time":
                self._apply_use_sim_time(bool(p.value))
        self._publish_parameter_event(params)

    def _publish_parameter_event(self, params, new: bool = False) -> None:
        if not hasattr(self, "_param_events"):
            return
        Event = message_class("rcl_interfaces/ParameterEvent")
        Param = message_class("rcl_interfaces/Parameter")
        Value = message_class("rcl_interfaces/ParameterValue")
        event = Event(node=self.fully_qualified_name)
        conversions.set_stamp(event.stamp, max(self._clock_now(), 0.0))
        items = [Param(name=p.name, value=to_parameter_value(Value, p.value, p.type)) for p in params]
        if new:
            event.new_parameters = items
        else:
            event.changed_parameters = items
        self._param_events.publish(event)
