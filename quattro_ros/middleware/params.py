"""Node parameters with ROS semantics, in pure Python (used by the DDS middleware).

- A parameter's type is fixed by its default at declaration (ROS static
  typing): bool, int, float, str, or a list of one of them (an empty default
  list is a double array). An int is accepted where a float is declared (and
  converted), the one leniency over ROS.
- Overrides from the command line / params files are applied at declaration;
  overrides for names that are never declared are kept (ROS semantics).
- ``choices`` and ``value_range = (lo, hi[, step])`` are enforced at
  declaration and on every set; ``read_only`` parameters reject every set.
- A set is checked whole before anything changes: each value (declared,
  read-only, type, choices, range), then the on-set callbacks in the order
  they were added, which get ``{name: new value}`` and return ``(ok, reason)``
  (or a bare bool) and only check; a rejected set leaves every old value in
  place. Then the values are stored, the parameter event goes out, and the
  post-set callbacks (``{name: new value}``, in the order added) apply them:
  rclpy's order (its on-set callbacks run newest first, but the rclpy
  adapter registers one that runs ours in this order).

Also here: the ``rcl_interfaces/ParameterValue`` and ``ParameterDescriptor``
conversions, duck-typed over the message classes, shared by the parameter
services and ``quattro param``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

NOT_SET, BOOL, INTEGER, DOUBLE, STRING, BYTE_ARRAY, BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY = range(10)
TYPE_NAMES = {NOT_SET: "not set", BOOL: "bool", INTEGER: "integer", DOUBLE: "double", STRING: "string",
              BYTE_ARRAY: "byte array", BOOL_ARRAY: "bool array", INTEGER_ARRAY: "integer array",
              DOUBLE_ARRAY: "double array", STRING_ARRAY: "string array"}


class ParameterError(ValueError):
    """Declaring, getting or setting a parameter failed; the text says which and why."""


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def type_of(value) -> int:
    """ROS ParameterType of a Python value (raises ParameterError if it has none)."""
    if isinstance(value, bool):
        return BOOL
    if _is_int(value):
        return INTEGER
    if isinstance(value, float):
        return DOUBLE
    if isinstance(value, str):
        return STRING
    if isinstance(value, (bytes, bytearray)):
        return BYTE_ARRAY
    if isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
        items = list(value.tolist() if hasattr(value, "tolist") else value)
        if not items or all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items) \
                and any(isinstance(v, float) for v in items):
            return DOUBLE_ARRAY
        if all(isinstance(v, bool) for v in items):
            return BOOL_ARRAY
        if all(_is_int(v) for v in items):
            return INTEGER_ARRAY
        if all(isinstance(v, str) for v in items):
            return STRING_ARRAY
    raise ParameterError(f"value {value!r} has no ROS parameter type (bool, int, float, str, or a list of one)")


def coerce(name: str, value, ptype: int):
    """``value`` as the declared type ``ptype``, or ParameterError naming both types."""
    if hasattr(value, "tolist") and not isinstance(value, (bytes, bytearray)):
        value = value.tolist()
    if isinstance(value, tuple):
        value = list(value)
    got = type_of(value)
    if got == ptype:
        return list(value) if isinstance(value, list) else value
    if ptype == DOUBLE and got == INTEGER:
        return float(value)
    if ptype == DOUBLE_ARRAY and got == INTEGER_ARRAY:
        return [float(v) for v in value]
    if isinstance(value, list) and not value and ptype in (BOOL_ARRAY, INTEGER_ARRAY, STRING_ARRAY):
        return []
    raise ParameterError(f"parameter '{name}' is of type {TYPE_NAMES[ptype]}; "
                         f"got {TYPE_NAMES.get(got, '?')} {value!r}")


@dataclass
class Parameter:
    name: str
    value: object
    type: int
    description: str = ""
    read_only: bool = False
    choices: tuple | None = None
    value_range: tuple | None = None  # (lo, hi) or (lo, hi, step)

    @property
    def constraints(self) -> str:
        parts = []
        if self.choices is not None:
            parts.append("one of: " + ", ".join(str(c) for c in self.choices))
        if self.value_range is not None:
            lo, hi, *step = self.value_range
            parts.append(f"in [{lo}, {hi}]" + (f" step {step[0]}" if step and step[0] else ""))
        return "; ".join(parts)

    def check(self, value) -> str | None:
        """None if ``value`` (already of the right type) satisfies the constraints, else why not."""
        if self.choices is not None and value not in self.choices:
            return f"parameter '{self.name}' = {value!r} is not one of {list(self.choices)}"
        if self.value_range is not None:
            lo, hi, *step = self.value_range
            for v in (value if isinstance(value, list) else [value]):
                if not (lo <= v <= hi):
                    return f"parameter '{self.name}' = {v!r} is out of range [{lo}, {hi}]"
                if step and step[0]:
                    k = (v - lo) / step[0]
                    if v != hi and abs(k - round(k)) > 1e-9:
                        return f"parameter '{self.name}' = {v!r} is not {lo} + k*{step[0]}"
        if isinstance(value, float) and not math.isfinite(value) and self.value_range is not None:
            return f"parameter '{self.name}' = {value!r} is not finite"
        return None


class ParameterStore:
    """The parameters of one node."""

    def __init__(self, overrides: dict | None = None):
        self.overrides = dict(overrides or {})
        self._params: dict[str, Parameter] = {}
        self._callbacks, self._post_set = [], []
        self.on_change = None   # called with [Parameter] after every successful set (parameter events)

    def declare(self, name: str, default, description: str = "", read_only: bool = False, choices=None,
                value_range=None):
        if name in self._params:
            raise ParameterError(f"parameter '{name}' is already declared")
        ptype = type_of(default)
        if value_range is not None and (len(value_range) not in (2, 3) or value_range[0] > value_range[1]):
            raise ParameterError(f"parameter '{name}': value_range must be (lo, hi) or (lo, hi, step), "
                                 f"got {value_range!r}")
        p = Parameter(name, coerce(name, default, ptype), ptype, description, read_only,
                      tuple(choices) if choices is not None else None,
                      tuple(value_range) if value_range is not None else None)
        if name in self.overrides:
            try:
                p.value = coerce(name, self.overrides[name], ptype)
            except ParameterError as exc:
                raise ParameterError(f"override {name}:={self.overrides[name]!r}: {exc}") from None
        problem = p.check(p.value)
        if problem:
            raise ParameterError(problem + (" (from an override)" if name in self.overrides else " (default)"))
        self._params[name] = p
        return p.value

    def has(self, name: str) -> bool:
        return name in self._params

    def get(self, name: str):
        if name not in self._params:
            raise ParameterError(f"parameter '{name}' is not declared; declared: {sorted(self._params)}")
        return self._params[name].value

    def describe(self, name: str) -> Parameter:
        if name not in self._params:
            raise ParameterError(f"parameter '{name}' is not declared")
        return self._params[name]

    def names(self) -> list[str]:
        return sorted(self._params)

    # The node API's name, so that a store stands in for a node in a run without the graph.
    declare_parameter = declare

    def add_callback(self, callback) -> None:
        """A check of every set, after the per-value checks; it must change nothing."""
        self._callbacks.append(callback)

    def add_post_set_callback(self, callback) -> None:
        """Called with ``{name: new value}`` once a set succeeded and the values are stored."""
        self._post_set.append(callback)

    def set(self, values: dict) -> tuple[bool, str]:
        """Set several parameters at once (all or none). Returns ``(ok, reason)``."""
        new = {}
        for name, value in values.items():
            if name not in self._params:
                return False, f"parameter '{name}' is not declared"
            p = self._params[name]
            if p.read_only:
                return False, f"parameter '{name}' is read-only"
            try:
                new[name] = coerce(name, value, p.type)
            except ParameterError as exc:
                return False, str(exc)
            problem = p.check(new[name])
            if problem:
                return False, problem
        for callback in self._callbacks:
            result = callback(dict(new))
            ok, reason = (result, "") if isinstance(result, bool) else (bool(result[0]), str(result[1]))
            if not ok:
                return False, reason or "rejected by the node"
        for name, value in new.items():
            self._params[name].value = value
        if self.on_change and new:
            self.on_change([self._params[n] for n in new])
        for callback in self._post_set:
            callback(dict(new))
        return True, ""


# ---------------------------------------------------------------- rcl_interfaces conversions

_VALUE_FIELDS = {BOOL: "bool_value", INTEGER: "integer_value", DOUBLE: "double_value", STRING: "string_value",
                 BYTE_ARRAY: "byte_array_value", BOOL_ARRAY: "bool_array_value",
                 INTEGER_ARRAY: "integer_array_value", DOUBLE_ARRAY: "double_array_value",
                 STRING_ARRAY: "string_array_value"}


def to_parameter_value(cls, value, ptype: int | None = None):
    """Python value -> ``rcl_interfaces/ParameterValue`` instance of ``cls`` (None -> NOT_SET)."""
    msg = cls()
    if value is None:
        msg.type = NOT_SET
        return msg
    ptype = type_of(value) if ptype is None else ptype
    msg.type = ptype
    if ptype == BYTE_ARRAY:
        value = list(value)
    setattr(msg, _VALUE_FIELDS[ptype], list(value) if isinstance(value, (list, tuple)) else value)
    return msg


def from_parameter_value(msg):
    """``rcl_interfaces/ParameterValue`` -> Python value (None for NOT_SET)."""
    ptype = int(msg.type)
    if ptype == NOT_SET:
        return None
    if ptype not in _VALUE_FIELDS:
        raise ParameterError(f"unknown ParameterValue type {ptype}")
    value = getattr(msg, _VALUE_FIELDS[ptype])
    if ptype == BYTE_ARRAY:
        return bytes(value)
    if ptype >= BOOL_ARRAY:
        return list(value)
    return value


def fill_descriptor(msg, p: Parameter, range_classes=None):
    """Fill an ``rcl_interfaces/ParameterDescriptor``; range_classes = (FloatingPointRange, IntegerRange)."""
    msg.name, msg.type, msg.description = p.name, p.type, p.description
    msg.additional_constraints, msg.read_only, msg.dynamic_typing = p.constraints, p.read_only, False
    if p.value_range is not None and range_classes is not None:
        lo, hi, *step = p.value_range
        if p.type in (DOUBLE, DOUBLE_ARRAY):
            r = range_classes[0]()
            r.from_value, r.to_value, r.step = float(lo), float(hi), float(step[0] if step else 0.0)
            msg.floating_point_range = [r]
        elif p.type in (INTEGER, INTEGER_ARRAY):
            r = range_classes[1]()
            r.from_value, r.to_value, r.step = int(lo), int(hi), int(step[0] if step else 0)
            msg.integer_range = [r]
    return msg


def list_matches(name: str, prefixes, depth: int) -> bool:
    """rclcpp's ListParameters filter: prefixes (empty = all) and depth (0 = unlimited)."""
    if not prefixes:
        return depth == 0 or name.count(".") < depth
    for prefix in prefixes:
        if name == prefix:
            return True
        if name.startswith(prefix + ".") and (depth == 0 or name[len(prefix) + 1:].count(".") < depth):
            return True
    return False
