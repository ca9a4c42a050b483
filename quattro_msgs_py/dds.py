"""Cyclone DDS IDL structs for the ROS 2 types in :mod:`quattro_msgs_py.definitions`.

Needs ``cyclonedds``; nothing else in :mod:`quattro_msgs_py` does.

Every struct is ``@annotate.final`` (XCDR1, the only encoding rmw_cyclonedds
accepts) and carries ROS 2's DDS type name, ``pkg::msg::dds_::Name_``. The
classes are built from the definition table so that the wire layout and the
RIHS01 hash come from one source; instances behave like rclpy messages for
field access (``JointState().header.stamp.sec``), with zero / empty defaults.

Service types (``pkg::srv::dds_::Name_Request_`` / ``Name_Response_``) get the
two members rmw_cyclonedds puts in front of every request and reply,
``guid: uint64`` and ``seq: int64``.

    >>> from quattro_msgs_py import dds
    >>> msg = dds.message_class("sensor_msgs/JointState")()
    >>> dds.dds_type_name("sensor_msgs/msg/JointState")
    'sensor_msgs::msg::dds_::JointState_'
"""
from __future__ import annotations

import dataclasses
import functools

from cyclonedds.idl import IdlMeta, IdlStruct, annotations as annotate, types as t

from .definitions import DEFAULTS, MESSAGES, SERVICES, canonical_name, parse_field_type

_PRIMITIVE_IDL = {
    "bool": bool, "byte": t.byte, "char": t.uint8, "int8": t.int8, "uint8": t.uint8, "int16": t.int16,
    "uint16": t.uint16, "int32": t.int32, "uint32": t.uint32, "int64": t.int64, "uint64": t.uint64,
    "float32": t.float32, "float64": t.float64, "string": str,
}
_PRIMITIVE_DEFAULT = {"bool": False, "float32": 0.0, "float64": 0.0, "string": ""}


def dds_type_name(ros_name: str) -> str:
    """``pkg/msg/Name`` -> ``pkg::msg::dds_::Name_`` (also for ``pkg/srv/Name_Request``)."""
    pkg, sub, name = ros_name.split("/")
    return f"{pkg}::{sub}::dds_::{name}_"


def _idl_field(ftype: str):
    """(IDL annotation, default factory) for one field type."""
    base, kind, bound, string_bound = parse_field_type(ftype)
    if base in MESSAGES:
        elem, elem_default = message_class(base), message_class(base)
    else:
        elem = t.bounded_str[string_bound] if string_bound else _PRIMITIVE_IDL[base]
        value = _PRIMITIVE_DEFAULT.get(base, 0)
        elem_default = lambda value=value: value  # noqa: E731
    if kind == "single":
        return elem, elem_default
    if kind == "array":
        return t.array[elem, bound], lambda: [elem_default() for _ in range(bound)]
    if kind == "bounded_sequence":
        return t.sequence[elem, bound], list
    return t.sequence[elem], list


def _make_struct(class_name: str, typename: str, fields: list[tuple[str, str]], defaults=None,
                 prefix: list[tuple[str, object]] = ()):
    namespace = IdlMeta.__prepare__(class_name, (IdlStruct,), typename=typename)
    for fname, annotation in prefix:
        namespace["__annotations__"][fname] = annotation
        namespace[fname] = 0
    for fname, ftype in fields:
        annotation, factory = _idl_field(ftype)
        namespace["__annotations__"][fname] = annotation
        if defaults and fname in defaults:
            namespace[fname] = defaults[fname]
        else:
            namespace[fname] = dataclasses.field(default_factory=factory)
    cls = IdlMeta(class_name, (IdlStruct,), namespace, typename=typename)
    cls = annotate.final(cls)
    return dataclasses.dataclass(cls)


def message_class(type_key: str) -> type:
    """The IDL struct class of a message, e.g. ``message_class("nav_msgs/Odometry")`` (one class per type)."""
    return _message_class(canonical_name(type_key))


@functools.lru_cache(maxsize=None)
def _message_class(name: str) -> type:
    if name not in MESSAGES:
        raise KeyError(f"no message definition for '{name}'; known: {sorted(MESSAGES)}")
    return _make_struct(name.rsplit("/", 1)[1], dds_type_name(name), MESSAGES[name], DEFAULTS.get(name))


@functools.lru_cache(maxsize=None)
def service_classes(srv: str) -> tuple[type, type]:
    """(Request, Response) wire structs of a service, each with the ``guid, seq`` header first."""
    if srv not in SERVICES:
        raise KeyError(f"no service definition for '{srv}'; known: {sorted(SERVICES)}")
    request, response = SERVICES[srv]
    header = [("guid", t.uint64), ("seq", t.int64)]
    short = srv.rsplit("/", 1)[1]
    return (_make_struct(f"{short}_Request", dds_type_name(f"{srv}_Request"), request, prefix=header),
            _make_struct(f"{short}_Response", dds_type_name(f"{srv}_Response"), response, prefix=header))


class MessageTypes:
    """Message factory by ROS type key: ``types.JointState()`` or ``types["sensor_msgs/JointState"]()``.

    The rclpy middleware provides the same interface over the generated rclpy
    classes, so node code never depends on which one it got.
    """

    def __init__(self, resolve):
        self._resolve = resolve
        self._short = {name.rsplit("/", 1)[1]: name for name in MESSAGES}

    def __getitem__(self, type_key: str):
        return self._resolve(canonical_name(type_key))

    def __getattr__(self, short_name: str):
        if short_name.startswith("_") or short_name not in self._short:
            raise AttributeError(f"no message type named '{short_name}'")
        return self._resolve(self._short[short_name])


types = MessageTypes(message_class)
