"""RIHS01 type hashes (REP 2011), computed from :mod:`quattro_msgs_py.definitions`.

The hash is SHA-256 over a JSON rendering of the type description
(``type_description_interfaces``): the type's own fields plus every type it
references (transitively, sorted by name), each field as its name and
``{type_id, capacity, string_capacity, nested_type_name}``, default values
left out. A service's description has three fields (request, response and
the Jazzy service-event message).

rmw_cyclonedds puts ``typehash=RIHS01_<hex>;`` in every endpoint's USER_DATA;
endpoints without it still work but make rmw log a warning per endpoint.
"""
from __future__ import annotations

import functools
import hashlib
import json

from .definitions import MESSAGES, SERVICES, canonical_name, parse_field_type

_TYPE_IDS = {
    "nested": 1, "int8": 2, "uint8": 3, "int16": 4, "uint16": 5, "int32": 6, "uint32": 7,
    "int64": 8, "uint64": 9, "float32": 10, "float64": 11, "char": 13, "bool": 15,
    "byte": 16, "string": 17, "bounded_string": 21,
}
_KIND_OFFSET = {"single": 0, "array": 48, "bounded_sequence": 96, "sequence": 144}


def _field_type(text: str) -> dict:
    base, kind, bound, string_bound = parse_field_type(text)
    if base in MESSAGES or "/" in base:
        key, nested = "nested", base
    elif base == "string" and string_bound is not None:
        key, nested = "bounded_string", ""
    else:
        key, nested = base, ""
    return {"type_id": _TYPE_IDS[key] + _KIND_OFFSET[kind], "capacity": bound or 0,
            "string_capacity": string_bound or 0, "nested_type_name": nested}


def _service_parts(srv: str) -> dict[str, list[tuple[str, str]]]:
    request, response = SERVICES[srv]
    return {
        srv: [("request_message", f"{srv}_Request"), ("response_message", f"{srv}_Response"),
              ("event_message", f"{srv}_Event")],
        f"{srv}_Request": request,
        f"{srv}_Response": response,
        f"{srv}_Event": [("info", "service_msgs/msg/ServiceEventInfo"), ("request", f"{srv}_Request[<=1]"),
                         ("response", f"{srv}_Response[<=1]")],
    }


def _describe(name: str, fields: list[tuple[str, str]]) -> dict:
    return {"type_name": name,
            "fields": [{"name": fname, "type": _field_type(ftype)} for fname, ftype in fields]}


@functools.lru_cache(maxsize=None)
def type_hash(type_key: str) -> str:
    """``"RIHS01_<64 hex>"`` for a message (``pkg/msg/T`` or ``pkg/T``) or service (``pkg/srv/T``)."""
    name = type_key if "/srv/" in type_key else canonical_name(type_key)
    local = _service_parts(name) if name in SERVICES else {}
    if name not in MESSAGES and name not in local:
        raise KeyError(f"no definition for '{type_key}' in quattro_msgs_py.definitions")

    def fields_of(n):
        return local[n] if n in local else MESSAGES[n]

    referenced, stack = set(), [name]
    while stack:
        for _, ftype in fields_of(stack.pop()):
            nested = _field_type(ftype)["nested_type_name"]
            if nested and nested not in referenced:
                referenced.add(nested)
                stack.append(nested)
    referenced.discard(name)
    doc = {"type_description": _describe(name, fields_of(name)),
           "referenced_type_descriptions": [_describe(n, fields_of(n)) for n in sorted(referenced)]}
    # separators as in rosidl_generator_type_description: ", " and ": "
    text = json.dumps(doc, separators=(", ", ": "))
    return "RIHS01_" + hashlib.sha256(text.encode("utf-8")).hexdigest()


def user_data(type_key: str, extra: str = "") -> bytes:
    """USER_DATA bytes for an endpoint: ``[extra]typehash=RIHS01_...;``."""
    return f"{extra}typehash={type_hash(type_key)};".encode("ascii")
