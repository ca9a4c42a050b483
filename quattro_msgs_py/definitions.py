"""ROS 2 message and service definitions, as data.

These are the field layouts of the common_interfaces (and rcl_interfaces,
rmw_dds_common) types the graph uses, transcribed from ROS 2 Jazzy's ``.msg``
and ``.srv`` files, in ROS's own field-type syntax:

- primitives: ``bool byte char int8 uint8 ... int64 uint64 float32 float64 string``
- bounded string: ``string<=256``
- nested type: ``pkg/msg/Name``
- fixed array ``T[36]``, unbounded sequence ``T[]``, bounded sequence ``T[<=1]``

One table feeds two consumers that must agree: the RIHS01 type hashes
(:mod:`quattro_msgs_py.type_hash`) and the Cyclone DDS IDL structs
(:mod:`quattro_msgs_py.dds`). Because the hash covers every field name, type
and position, matching the hashes Jazzy publishes proves the layouts here are
the real ones. Default values (only ``Quaternion.w = 1.0`` differs from zero)
are not part of the hash.

Pure Python: importing this module needs neither ROS nor cyclonedds.
"""
from __future__ import annotations

# type name -> ordered list of (field name, field type)
MESSAGES: dict[str, list[tuple[str, str]]] = {
    "builtin_interfaces/msg/Time": [("sec", "int32"), ("nanosec", "uint32")],
    "builtin_interfaces/msg/Duration": [("sec", "int32"), ("nanosec", "uint32")],
    "std_msgs/msg/Header": [("stamp", "builtin_interfaces/msg/Time"), ("frame_id", "string")],
    "std_msgs/msg/Float64": [("data", "float64")],
    "std_msgs/msg/String": [("data", "string")],
    "std_msgs/msg/MultiArrayDimension": [("label", "string"), ("size", "uint32"), ("stride", "uint32")],
    "std_msgs/msg/MultiArrayLayout": [("dim", "std_msgs/msg/MultiArrayDimension[]"), ("data_offset", "uint32")],
    "std_msgs/msg/Float64MultiArray": [("layout", "std_msgs/msg/MultiArrayLayout"), ("data", "float64[]")],
    "sensor_msgs/msg/JointState": [
        ("header", "std_msgs/msg/Header"), ("name", "string[]"), ("position", "float64[]"),
        ("velocity", "float64[]"), ("effort", "float64[]")],
    "geometry_msgs/msg/Point": [("x", "float64"), ("y", "float64"), ("z", "float64")],
    "geometry_msgs/msg/Quaternion": [("x", "float64"), ("y", "float64"), ("z", "float64"), ("w", "float64")],
    "geometry_msgs/msg/Vector3": [("x", "float64"), ("y", "float64"), ("z", "float64")],
    "geometry_msgs/msg/Pose": [("position", "geometry_msgs/msg/Point"),
                               ("orientation", "geometry_msgs/msg/Quaternion")],
    "geometry_msgs/msg/PoseWithCovariance": [("pose", "geometry_msgs/msg/Pose"), ("covariance", "float64[36]")],
    "geometry_msgs/msg/Twist": [("linear", "geometry_msgs/msg/Vector3"), ("angular", "geometry_msgs/msg/Vector3")],
    "geometry_msgs/msg/TwistWithCovariance": [("twist", "geometry_msgs/msg/Twist"), ("covariance", "float64[36]")],
    "geometry_msgs/msg/PoseStamped": [("header", "std_msgs/msg/Header"), ("pose", "geometry_msgs/msg/Pose")],
    "nav_msgs/msg/Odometry": [
        ("header", "std_msgs/msg/Header"), ("child_frame_id", "string"),
        ("pose", "geometry_msgs/msg/PoseWithCovariance"), ("twist", "geometry_msgs/msg/TwistWithCovariance")],
    "nav_msgs/msg/Path": [("header", "std_msgs/msg/Header"), ("poses", "geometry_msgs/msg/PoseStamped[]")],
    "rosgraph_msgs/msg/Clock": [("clock", "builtin_interfaces/msg/Time")],
    "diagnostic_msgs/msg/KeyValue": [("key", "string"), ("value", "string")],
    "diagnostic_msgs/msg/DiagnosticStatus": [
        ("level", "byte"), ("name", "string"), ("message", "string"), ("hardware_id", "string"),
        ("values", "diagnostic_msgs/msg/KeyValue[]")],
    "diagnostic_msgs/msg/DiagnosticArray": [
        ("header", "std_msgs/msg/Header"), ("status", "diagnostic_msgs/msg/DiagnosticStatus[]")],
    # rcl_interfaces: what the parameter services carry
    "rcl_interfaces/msg/ParameterValue": [
        ("type", "uint8"), ("bool_value", "bool"), ("integer_value", "int64"), ("double_value", "float64"),
        ("string_value", "string"), ("byte_array_value", "byte[]"), ("bool_array_value", "bool[]"),
        ("integer_array_value", "int64[]"), ("double_array_value", "float64[]"),
        ("string_array_value", "string[]")],
    "rcl_interfaces/msg/Parameter": [("name", "string"), ("value", "rcl_interfaces/msg/ParameterValue")],
    "rcl_interfaces/msg/SetParametersResult": [("successful", "bool"), ("reason", "string")],
    "rcl_interfaces/msg/FloatingPointRange": [("from_value", "float64"), ("to_value", "float64"),
                                              ("step", "float64")],
    "rcl_interfaces/msg/IntegerRange": [("from_value", "int64"), ("to_value", "int64"), ("step", "uint64")],
    "rcl_interfaces/msg/ParameterDescriptor": [
        ("name", "string"), ("type", "uint8"), ("description", "string"), ("additional_constraints", "string"),
        ("read_only", "bool"), ("dynamic_typing", "bool"),
        ("floating_point_range", "rcl_interfaces/msg/FloatingPointRange[<=1]"),
        ("integer_range", "rcl_interfaces/msg/IntegerRange[<=1]")],
    "rcl_interfaces/msg/ListParametersResult": [("names", "string[]"), ("prefixes", "string[]")],
    "rcl_interfaces/msg/ParameterEvent": [
        ("stamp", "builtin_interfaces/msg/Time"), ("node", "string"),
        ("new_parameters", "rcl_interfaces/msg/Parameter[]"),
        ("changed_parameters", "rcl_interfaces/msg/Parameter[]"),
        ("deleted_parameters", "rcl_interfaces/msg/Parameter[]")],
    # service_msgs: every Jazzy service type embeds an Event message that uses this.
    # (client_gid is char[16] in the .msg; rosidl turns msg char into IDL uint8, and the hash follows the IDL)
    "service_msgs/msg/ServiceEventInfo": [
        ("event_type", "uint8"), ("stamp", "builtin_interfaces/msg/Time"), ("client_gid", "uint8[16]"),
        ("sequence_number", "int64")],
    # rmw_dds_common: the node announcement on ros_discovery_info
    "rmw_dds_common/msg/Gid": [("data", "uint8[16]")],
    "rmw_dds_common/msg/NodeEntitiesInfo": [
        ("node_namespace", "string<=256"), ("node_name", "string<=256"),
        ("reader_gid_seq", "rmw_dds_common/msg/Gid[]"), ("writer_gid_seq", "rmw_dds_common/msg/Gid[]")],
    "rmw_dds_common/msg/ParticipantEntitiesInfo": [
        ("gid", "rmw_dds_common/msg/Gid"), ("node_entities_info_seq", "rmw_dds_common/msg/NodeEntitiesInfo[]")],
}

# service type name -> (request fields, response fields)
SERVICES: dict[str, tuple[list[tuple[str, str]], list[tuple[str, str]]]] = {
    "rcl_interfaces/srv/ListParameters": (
        [("prefixes", "string[]"), ("depth", "uint64")],
        [("result", "rcl_interfaces/msg/ListParametersResult")]),
    "rcl_interfaces/srv/GetParameters": (
        [("names", "string[]")],
        [("values", "rcl_interfaces/msg/ParameterValue[]")]),
    "rcl_interfaces/srv/SetParameters": (
        [("parameters", "rcl_interfaces/msg/Parameter[]")],
        [("results", "rcl_interfaces/msg/SetParametersResult[]")]),
    "rcl_interfaces/srv/SetParametersAtomically": (
        [("parameters", "rcl_interfaces/msg/Parameter[]")],
        [("result", "rcl_interfaces/msg/SetParametersResult")]),
    "rcl_interfaces/srv/DescribeParameters": (
        [("names", "string[]")],
        [("descriptors", "rcl_interfaces/msg/ParameterDescriptor[]")]),
    "rcl_interfaces/srv/GetParameterTypes": (
        [("names", "string[]")],
        [("types", "uint8[]")]),
}

# Non-zero defaults (as in the .msg files); everything else defaults to zero / empty.
DEFAULTS: dict[str, dict[str, object]] = {
    "geometry_msgs/msg/Quaternion": {"w": 1.0},
}

PRIMITIVES = ("bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32",
              "int64", "uint64", "float32", "float64", "string")


def canonical_name(type_key: str) -> str:
    """``"sensor_msgs/JointState"`` or ``"sensor_msgs/msg/JointState"`` -> ``"sensor_msgs/msg/JointState"``."""
    parts = type_key.strip("/").split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3 and parts[1] in ("msg", "srv"):
        return "/".join(parts)
    raise ValueError(f"message type '{type_key}' is not 'package/Name' or 'package/msg/Name'")


def parse_field_type(text: str) -> tuple[str, str, int | None, int | None]:
    """Split a field type into ``(base, kind, bound, string_bound)``.

    kind is ``"single"``, ``"array"`` (bound = length), ``"sequence"``
    (bound = None) or ``"bounded_sequence"`` (bound = max length);
    string_bound is the ``N`` of ``string<=N`` (None otherwise).
    """
    kind, bound = "single", None
    if text.endswith("]"):
        text, inner = text[:-1].split("[", 1)
        if inner == "":
            kind = "sequence"
        elif inner.startswith("<="):
            kind, bound = "bounded_sequence", int(inner[2:])
        else:
            kind, bound = "array", int(inner)
    string_bound = None
    if text.startswith("string<="):
        text, string_bound = "string", int(text[len("string<="):])
    if text not in PRIMITIVES and text not in MESSAGES and "/srv/" not in text:
        raise KeyError(f"unknown field type '{text}'")
    return text, kind, bound, string_bound
