"""The rclpy middleware: the same small node API over rclpy (ROS 2 Jazzy), kept thin.

Only imported when ``QUATTRO_MIDDLEWARE=rclpy`` (or by default when rclpy is
importable). Everything ROS does itself (argument parsing, parameter
services, ``use_sim_time``, discovery) is left to rclpy; this layer maps our
plain-data QoS, the ``(ok, reason)`` on-set callbacks, ``choices`` and
``value_range`` onto rclpy's API.
"""
from __future__ import annotations

import importlib

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node as _RclpyNode
from rclpy.parameter import Parameter as _RclpyParameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from quattro_msgs_py import qos as q
from quattro_msgs_py.definitions import MESSAGES, canonical_name

from .params import Parameter, type_of, DOUBLE, DOUBLE_ARRAY, INTEGER, INTEGER_ARRAY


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


def init(argv=None) -> None:
    if not rclpy.ok():
        rclpy.init(args=argv)


def shutdown() -> None:
    if rclpy.ok():
        rclpy.shutdown()


def ok() -> bool:
    return rclpy.ok()


class RclpyNode:
    backend = "rclpy"

    def __init__(self, name: str, namespace: str | None = None, argv=None, domain_id: int | None = None):
        if not rclpy.ok():
            rclpy.init(args=argv, domain_id=domain_id)
        self._node = _RclpyNode(name, namespace=namespace or "")
        self.name = self._node.get_name()
        self.namespace = self._node.get_namespace()
        self.fully_qualified_name = self._node.get_fully_qualified_name()
        self.types = types
        self._constraints: dict[str, Parameter] = {}
        self._node.add_on_set_parameters_callback(self._check_choices)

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
        value = self._node.declare_parameter(name, default, descriptor).value
        problem = spec.check(value)
        if problem:
            raise ValueError(problem)
        self._constraints[name] = spec
        return value

    def _accept_int_override_for_float(self, name, default) -> None:
        # ROS rejects `-p dt:=1` for a double parameter; the DDS middleware accepts it, so do the same here.
        overrides = getattr(self._node, "_parameter_overrides", None)
        if isinstance(default, float) and overrides and name in overrides:
            override = overrides[name]
            if override.type_ == _RclpyParameter.Type.INTEGER:
                overrides[name] = _RclpyParameter(name, value=float(override.value))

    def get_parameter(self, name):
        return self._node.get_parameter(name).value

    def has_parameter(self, name) -> bool:
        return self._node.has_parameter(name)

    def set_parameters(self, values: dict):
        result = self._node.set_parameters_atomically([_RclpyParameter(n, value=v) for n, v in values.items()])
        return result.successful, result.reason

    def _check_choices(self, params):
        for p in params:
            spec = self._constraints.get(p.name)
            problem = spec.check(p.value) if spec is not None else None
            if problem:
                return SetParametersResult(successful=False, reason=problem)
        return SetParametersResult(successful=True)

    def add_on_set_parameters_callback(self, callback) -> None:
        def wrapped(params):
            result = callback({p.name: p.value for p in params})
            ok, reason = (result, "") if isinstance(result, bool) else result
            return SetParametersResult(successful=bool(ok), reason=str(reason))
        self._node.add_on_set_parameters_callback(wrapped)

    # ------------------------------------------------------------ graph
    def create_publisher(self, type_key, topic, qos=None):
        return self._node.create_publisher(types[type_key], topic, rclpy_qos(qos))

    def create_subscription(self, type_key, topic, callback, qos=None):
        return self._node.create_subscription(types[type_key], topic, callback, rclpy_qos(qos))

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
            rclpy.spin(self._node)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass

    def spin_once(self, timeout_s=None) -> None:
        rclpy.spin_once(self._node, timeout_sec=timeout_s)

    def destroy(self) -> None:
        self._node.destroy_node()
