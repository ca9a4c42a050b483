"""The rclpy middleware: the same small node API over rclpy (ROS 2 Jazzy), kept thin.

Only imported when ``QUATTRO_MIDDLEWARE=rclpy`` (or by default when rclpy is
importable). Like the DDS middleware it keeps to loopback unless ``CYCLONEDDS_URI``
is set (:mod:`.loopback`; rmw_cyclonedds reads that variable). Everything ROS does itself (argument parsing, parameter
services, ``use_sim_time``, discovery) is left to rclpy; this layer maps our
plain-data QoS, the ``(ok, reason)`` on-set checks and the post-set callbacks (run in the DDS
middleware's order), ``choices`` and ``value_range`` onto rclpy's API.
"""
from __future__ import annotations

import copy
import importlib
import signal
import threading
import time

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import (ConditionReachedException, ExternalShutdownException, ShutdownException,
                             SingleThreadedExecutor, TimeoutException)
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node as _RclpyNode
from rclpy.parameter import Parameter as _RclpyParameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from quattro_msgs_py import qos as q
from quattro_msgs_py.definitions import MESSAGES, canonical_name

from . import ros_args
from .loopback import ensure_cyclonedds_uri
from .params import Parameter, type_of, BOOL_ARRAY, DOUBLE, DOUBLE_ARRAY, INTEGER, INTEGER_ARRAY, STRING_ARRAY

# rclpy infers BYTE_ARRAY for an empty list (Parameter.Type.from_parameter_value([])); our empty default
# lists are double arrays (params.type_of), so those are declared with an explicit type.
_ARRAY_TYPES = {DOUBLE_ARRAY: "DOUBLE_ARRAY", INTEGER_ARRAY: "INTEGER_ARRAY", BOOL_ARRAY: "BOOL_ARRAY",
                STRING_ARRAY: "STRING_ARRAY"}


def rclpy_qos(profile) -> QoSProfile:
    profile = q.as_qos(profile)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=int(profile.depth),
        reliability=ReliabilityPolicy.RELIABLE if profile.reliability == q.RELIABLE else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if profile.durability == q.TRANSIENT_LOCAL
        else DurabilityPolicy.VOLATILE)


def _resolve(name: str):
    pkg, sub, short = name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{sub}"), short)


class RclpyTypes:
    """``types.JointState`` / ``types["sensor_msgs/JointState"]`` -> the rclpy message class."""

    def __init__(self):
        self._short = {name.rsplit("/", 1)[1]: name for name in MESSAGES}

    def __getitem__(self, type_key: str):
        return _resolve(canonical_name(type_key))

    def __getattr__(self, short_name: str):
        if short_name.startswith("_") or short_name not in self._short:
            raise AttributeError(f"no message type named '{short_name}'")
        return _resolve(self._short[short_name])


types = RclpyTypes()


# Contexts of nodes created with a domain id other than the default context's (one rclpy context
# is on one domain; rclpy.init(domain_id=...) only takes effect for the first node of a process).
_contexts: dict = {}


def _first_sigint_only_shuts_down() -> None:
    """rclpy's SIGINT handler shuts the contexts down (ok() turns False, spin returns) and then calls the
    handler it replaced; Python's default one would also raise KeyboardInterrupt wherever the main thread
    is (in destroy(), say: exit code -2 under ros2 launch). Installed before rclpy.init, so that rclpy
    chains to it: a SIGINT only shuts down; one more than a second later interrupts as usual (Ctrl-C under
    ros2 launch reaches each node twice at once: from the terminal and from launch)."""
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        return
    first = []

    def on_sigint(signum, frame):
        if first and time.monotonic() - first[0] > 1.0:
            signal.default_int_handler(signum, frame)
        first[:] = first or [time.monotonic()]
        shutdown()
    signal.signal(signal.SIGINT, on_sigint)


def init(argv=None) -> None:
    if not rclpy.ok():
        _first_sigint_only_shuts_down()
        ensure_cyclonedds_uri()
        rclpy.init(args=argv)


def shutdown() -> None:
    for context in list(_contexts.values()):
        _shut_down(context.try_shutdown, context.ok)
    _contexts.clear()
    if rclpy.ok():
        _shut_down(rclpy.shutdown, rclpy.ok)
        rclpy.uninstall_signal_handlers()     # rclpy.shutdown does it too, unless it raised


def _shut_down(shut, still_ok) -> None:
    """``shut()``, unless rclpy's own SIGINT handling got there first: it shuts the contexts down from its
    own thread, and between an ``ok()`` and the shutdown call it may already have, so the call raises
    (RCLError: rcl_shutdown already called). Seen under ros2 launch: a SIGINT during a solve killed
    mpc_node with exit code 1."""
    try:
        shut()
    except Exception:
        if still_ok():
            raise


def _context_for(argv, domain_id):
    """The context for a node on ``domain_id``: the default one (initialized here if need be) when the
    domain is its domain, else one context per extra domain. ``None`` stands for the default context."""
    if not rclpy.ok():
        _first_sigint_only_shuts_down()
        ensure_cyclonedds_uri()
        rclpy.init(args=argv, domain_id=domain_id)
        return None
    if domain_id is None or int(domain_id) == rclpy.get_default_context().get_domain_id():
        return None
    context = _contexts.get(int(domain_id))
    if context is None or not context.ok():
        context = rclpy.Context()
        rclpy.init(args=argv, context=context, domain_id=int(domain_id))
        _contexts[int(domain_id)] = context
    return context


def ok() -> bool:
    return rclpy.ok()


class _Publisher:
    """An rclpy publisher whose publish() is a no-op once its context is shut down: SIGINT/SIGTERM shut it
    down asynchronously, so a node's loop may publish once more before it sees ok() turn False."""

    def __init__(self, publisher, node):
        self._publisher, self._node, self._context = publisher, node, node.context

    def publish(self, msg) -> None:
        try:
            self._publisher.publish(msg)
        except Exception:   # rclpy's RCLError "publisher's context is invalid"
            if self._context.ok():
                raise

    def subscriber_nodes(self) -> set[str]:
        """Fully qualified names of the ROS nodes subscribed to this topic (the graph as rmw sees it)."""
        return {ros_args.fully_qualified_name(info.node_namespace, info.node_name)
                for info in self._node.get_subscriptions_info_by_topic(self._publisher.topic_name)}

    def __getattr__(self, name):
        return getattr(self._publisher, name)


class _BatchExecutor(SingleThreadedExecutor):
    """A single-threaded executor whose ``spin_batch`` runs every callback one wait finds ready.

    rclpy's ``spin_once`` runs one and rebuilds the wait set for the next (a change of timeout starts a
    new wait). Building it walks every entity of the node in Python (the parameter services, each
    subscription's QoS-event handlers): about 0.4 ms on a 2 GHz core, per message on a 100 Hz graph.
    ``_wait_for_ready_callbacks`` is the generator rclpy's own executors are built on.
    """

    def spin_batch(self, timeout_sec) -> int:
        ran = 0
        try:
            for handler, _entity, _node in self._wait_for_ready_callbacks(timeout_sec):
                handler()
                if handler.exception() is not None:
                    raise handler.exception()
                ran += 1
        except (TimeoutException, ShutdownException, ConditionReachedException):
            pass
        return ran


class RclpyNode:
    backend = "rclpy"

    def __init__(self, name: str, namespace: str | None = None, argv=None, domain_id: int | None = None):
        context = _context_for(argv, domain_id)
        self._node = _RclpyNode(name, namespace=namespace or "", context=context)
        # One executor per node: rclpy.spin_once(node) would share the global executor between threads
        # (e.g. quattro launch's Monitor thread) and is tied to the default context.
        self._executor = _BatchExecutor(context=context)
        self._executor.add_node(self._node)
        self.name = self._node.get_name()
        self.namespace = self._node.get_namespace()
        self.fully_qualified_name = self._node.get_fully_qualified_name()
        self.types = types
        self._constraints: dict[str, Parameter] = {}
        self._checks, self._post_set = [], []
        # One rclpy callback of each kind, added here once: rclpy runs on-set callbacks newest first, so ours
        # run through these two in the DDS middleware's order (each value's choices and range, then the
        # checks in the order they were added; after a successful set, the post-set callbacks in that order).
        self._node.add_on_set_parameters_callback(self._on_set)
        self._node.add_post_set_parameters_callback(self._on_post_set)

    # ------------------------------------------------------------ parameters
    def declare_parameter(self, name, default, description="", read_only=False, choices=None, value_range=None):
        spec = Parameter(name, default, type_of(default), description, read_only,
                         tuple(choices) if choices is not None else None,
                         tuple(value_range) if value_range is not None else None)
        descriptor = ParameterDescriptor(description=description, read_only=read_only,
                                         additional_constraints=spec.constraints)
        if value_range is not None:
            lo, hi, *step = value_range
            if spec.type in (DOUBLE, DOUBLE_ARRAY):
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(lo), to_value=float(hi), step=float(step[0] if step else 0.0))]
            elif spec.type in (INTEGER, INTEGER_ARRAY):
                descriptor.integer_range = [IntegerRange(
                    from_value=int(lo), to_value=int(hi), step=int(step[0] if step else 0))]
        self._accept_int_override_for_float(name, default)
        if isinstance(default, (list, tuple)) and not default and spec.type in _ARRAY_TYPES:
            value = self._declare_empty_array(name, getattr(_RclpyParameter.Type, _ARRAY_TYPES[spec.type]),
                                              descriptor)
        else:
            value = self._node.declare_parameter(name, default, descriptor).value
        problem = spec.check(value)
        if problem:
            raise ValueError(problem)
        self._constraints[name] = spec
        return value

    def _declare_empty_array(self, name, ptype, descriptor):
        """Declare a statically typed array whose default is empty: typed declaration (takes an override),
        then, without one, the empty value set explicitly (read_only applied after that)."""
        descriptor.type = ptype.value
        writable = copy.deepcopy(descriptor)   # rclpy keeps the descriptor object it is given
        writable.read_only = False
        value = self._node.declare_parameter(name, ptype, writable).value
        if value is None:
            self._node.set_parameters([_RclpyParameter(name, ptype, [])])
            value = []
        if descriptor.read_only:
            self._node.set_descriptor(name, descriptor)
        return list(value)

    def _accept_int_override_for_float(self, name, default) -> None:
        # ROS rejects `-p dt:=1` for a double parameter (and `-p x0:=[0, 1]` for a double array); the DDS
        # middleware accepts both, so do the same here.
        overrides = getattr(self._node, "_parameter_overrides", None)
        if not overrides or name not in overrides:
            return
        override = overrides[name]
        if isinstance(default, float) and override.type_ == _RclpyParameter.Type.INTEGER:
            overrides[name] = _RclpyParameter(name, value=float(override.value))
        elif isinstance(default, (list, tuple)) and type_of(default) == DOUBLE_ARRAY \
                and override.type_ == _RclpyParameter.Type.INTEGER_ARRAY:
            overrides[name] = _RclpyParameter(name, value=[float(v) for v in override.value])

    def get_parameter(self, name):
        return self._node.get_parameter(name).value

    def has_parameter(self, name) -> bool:
        return self._node.has_parameter(name)

    def set_parameters(self, values: dict):
        result = self._node.set_parameters_atomically([_RclpyParameter(n, value=v) for n, v in values.items()])
        return result.successful, result.reason

    def _on_set(self, params):
        for p in params:
            spec = self._constraints.get(p.name)
            problem = spec.check(p.value) if spec is not None else None
            if problem:
                return SetParametersResult(successful=False, reason=problem)
        changes = {p.name: p.value for p in params}
        for check in self._checks:
            result = check(dict(changes))
            ok, reason = (result, "") if isinstance(result, bool) else result
            if not ok:
                return SetParametersResult(successful=False, reason=str(reason) or "rejected by the node")
        return SetParametersResult(successful=True)

    def _on_post_set(self, params) -> None:
        changes = {p.name: p.value for p in params}
        for callback in self._post_set:
            callback(dict(changes))

    def add_on_set_parameters_callback(self, callback) -> None:
        self._checks.append(callback)

    def add_post_set_parameters_callback(self, callback) -> None:
        self._post_set.append(callback)

    # ------------------------------------------------------------ graph
    # rclpy gives every publisher and subscription QoS-event handlers that only log a mismatch; each is one
    # more entity in every wait set (about a third of a wait's cost with five topics). The peer with the
    # mismatched QoS logs it on its side, and `ros2 topic info -v` shows both.
    def create_publisher(self, type_key, topic, qos=None):
        publisher = self._node.create_publisher(types[type_key], topic, rclpy_qos(qos),
                                                event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))
        return _Publisher(publisher, self._node)

    def create_subscription(self, type_key, topic, callback, qos=None, with_source_time=False):
        take = callback
        if with_source_time:
            def take(msg, info):             # two parameters: rclpy passes the message info too
                callback(msg, info["source_timestamp"] * 1e-9)
        return self._node.create_subscription(types[type_key], topic, take, rclpy_qos(qos),
                                              event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))

    def create_timer(self, period_s, callback):
        return self._node.create_timer(period_s, callback)

    def resolve_topic_name(self, topic: str) -> str:
        return self._node.resolve_topic_name(topic)

    def now(self) -> float:
        return self._node.get_clock().now().nanoseconds * 1e-9

    def get_logger(self):
        return self._node.get_logger()

    # ------------------------------------------------------------ execution
    def spin(self) -> None:
        try:
            self._executor.spin()
        except (KeyboardInterrupt, ExternalShutdownException):
            pass

    def spin_once(self, timeout_s=None) -> None:
        # SIGINT/SIGTERM make rclpy shut the context down: the executor then raises ExternalShutdownException
        # (or RCLError, "context is not valid"). Callers loop on ok(), now False, and may spin once more
        # (e.g. to let writers deliver): after shutdown this only waits, as the DDS middleware's does.
        if self._node.context.ok():
            try:
                self._drain(timeout_s)
                return
            except ExternalShutdownException:
                pass
            except Exception:
                if self._node.context.ok():
                    raise
        time.sleep(min(max(timeout_s, 0.0), 1.0) if timeout_s is not None else 0.05)

    # The DDS middleware's spin_once runs every callback that is ready; nodes solve the newest of the
    # samples at hand after it, so here too it takes everything already waiting: batches until one finds
    # nothing (bounded, so that a flood cannot keep the caller from its own work forever).
    DRAIN_LIMIT = 100

    def _drain(self, timeout_s) -> None:
        if self._executor.spin_batch(timeout_s):
            for _ in range(self.DRAIN_LIMIT):
                if not self._executor.spin_batch(0.0):
                    return

    def destroy(self) -> None:
        self._executor.remove_node(self._node)
        self._executor.shutdown(timeout_sec=0.0)
        self._node.destroy_node()
