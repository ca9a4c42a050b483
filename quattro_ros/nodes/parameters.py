"""A node's parameters: one table, a frozen typed view of it, and the check-then-apply contract.

Each node module lists its parameters in a module-level ``PARAMETERS``
:class:`Table` of :class:`Param`. The table is plain data, importable without
loading the node's heavy dependencies, so ``quattro launch`` can route
``-p name:=value`` to the nodes that declare ``name``, and ``quattro sim``,
``quattro collect`` and the robots bench can take a node's settings the node's way
(:func:`settings_from_args`).

From the table a frozen settings type is made (one field per parameter, of the
default's type; lists become tuples). A node reads fields of its settings
object, never a parameter by name. :class:`NodeParameters` keeps that object
in step with the middleware's parameters:

1. the middleware checks each value (declared, read-only, type, choices, range);
2. then, for the whole set at once, the table's cross-field ``rules`` run on
   the settings the set would make;
3. only after every check passed, the values are stored and the post-set
   callback makes the new settings object and calls the node's ``apply``.

A refused set changes nothing: neither the parameters nor the node.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from quattro_ros.middleware.params import ParameterError, ParameterStore, coerce, type_of


@dataclass(frozen=True)
class Param:
    """One ROS parameter: its default fixes the type (ROS static typing).

    ``reload``: a change builds something anew (the MPC's predictor), off the control path.
    """

    name: str
    default: object
    description: str
    read_only: bool = False
    choices: tuple | None = None
    value_range: tuple | None = None
    reload: bool = False


class Table:
    """A node's parameter declarations and the settings type made from them.

    ``rules(settings, system)`` raises ValueError when the values together are not valid (a refused
    set, or a refused start); ``system`` is the resolved ``system`` parameter.
    """

    def __init__(self, node_name: str, params, rules=None):
        self.node_name, self.params, self.rules = node_name, tuple(params), rules
        self._types = {p.name: type_of(p.default) for p in self.params}
        self.Settings = dataclasses.make_dataclass(
            "".join(w.title() for w in node_name.split("_")) + "Settings",
            [(p.name, _python_type(p.default)) for p in self.params], frozen=True,
            namespace={"__post_init__": _make_typed(self), "replace": _replace})

    def __iter__(self):
        return iter(self.params)

    def names(self, reload: bool | None = None) -> tuple[str, ...]:
        """Every parameter's name, or those whose change does (``reload=True``) or does not need a reload."""
        return tuple(p.name for p in self.params if reload is None or p.reload == reload)

    def settings(self, values: dict):
        """The frozen settings for ``{name: value}`` (every parameter), typed as declared."""
        return self.Settings(**values)

    def check(self, settings, system) -> None:
        if self.rules is not None:
            self.rules(settings, system)


def _python_type(default) -> type:
    return tuple if isinstance(default, (list, tuple)) else type(default)


def _make_typed(table: Table):
    def __post_init__(self):
        # Each value as its declared ROS type (an int for a float parameter is a float), lists frozen as tuples.
        for name, ptype in table._types.items():
            value = coerce(name, getattr(self, name), ptype)
            object.__setattr__(self, name, tuple(value) if isinstance(value, list) else value)
    return __post_init__


def _replace(self, **changes):
    """A copy with ``changes``; ValueError (ParameterError) for a name not declared or a wrong type."""
    try:
        return dataclasses.replace(self, **changes)
    except TypeError as exc:
        raise ParameterError(str(exc)) from None


def declare_all(target, params, defaults: dict | None = None) -> dict:
    """Declare every :class:`Param` on ``target`` (a middleware node, or a :class:`ParameterStore` for a
    run without the graph); returns ``{name: value}`` after overrides.

    ``defaults``: declared defaults in place of the table's (a task file's ``mpc:`` settings); the
    command line and params files still override them. A name the table lacks is an error.
    """
    defaults = dict(defaults or {})
    unknown = sorted(set(defaults) - {p.name for p in params})
    if unknown:
        raise ValueError(f"no parameter {unknown[0]!r} (named in the task file's mpc:); "
                         f"the parameters: {', '.join(p.name for p in params)}")
    return {p.name: target.declare_parameter(p.name, _typed(p, defaults.get(p.name, p.default)), p.description,
                                             read_only=p.read_only, choices=list(p.choices) if p.choices else None,
                                             value_range=p.value_range)
            for p in params}


def _typed(param: Param, value):
    """A default from a task file as the parameter's type (YAML's 1 for a float parameter is 1.0)."""
    if isinstance(param.default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if type(value) is not type(param.default) and not (isinstance(param.default, list) and isinstance(value, list)):
        raise ValueError(f"parameter {param.name} is a {type(param.default).__name__}, the task file gives "
                         f"{value!r}")
    return value


def declare_settings(target, table: Table, task_defaults: bool = False):
    """Declare ``table`` on ``target``; returns ``(settings, system)`` once the table's rules passed.

    ``system`` (every table's first parameter) is declared and resolved first; with ``task_defaults``
    a task file's ``mpc:`` settings are the other parameters' defaults (the command line still wins).
    """
    from quattro_ros.assembly.factory import resolve_system

    first, rest = table.params[:1], table.params[1:]
    assert first[0].name == "system", f"{table.node_name}: the first parameter must be system"
    values = declare_all(target, first)
    system = resolve_system(values["system"])
    values.update(declare_all(target, rest, getattr(system, "mpc_params", None) if task_defaults else None))
    settings = table.settings(values)
    table.check(settings, system)
    return settings, system


def overrides_from_args(table: Table, params_files=(), assignments=()) -> dict:
    """``{name: value}`` that ``--params-file FILE`` and ``-p NAME:=VALUE`` set for ``table``'s node, as ROS
    reads them (``-p`` wins; a node key such as ``/**/mpc_node`` matches). A name the node does not declare
    is refused: a node would keep it unused, silently."""
    from quattro_ros.middleware import ros_args

    argv = ["--ros-args"] + [a for f in params_files for a in ("--params-file", str(f))] \
        + [a for text in assignments for a in ("-p", text)]
    try:
        overrides = ros_args.parameter_overrides(ros_args.parse_ros_args(argv), "/" + table.node_name)
    except ros_args.RosArgsError as exc:
        raise ParameterError(str(exc)) from None
    unknown = sorted(set(overrides) - set(table.names()) - {"use_sim_time"})
    if unknown:
        raise ParameterError(f"{table.node_name} has no parameter {unknown[0]!r}; its parameters: "
                             f"{', '.join(table.names())}")
    return overrides


def settings_from_args(table: Table, params_files=(), assignments=(), task_defaults: bool = False,
                       given: dict | None = None):
    """``(settings, system)`` of ``table``'s node from ``--params-file`` and ``-p`` (:func:`overrides_from_args`)
    and then ``given`` (``{name: value}``, a tool's own flags), with the node's checks, for a run without the
    graph (``quattro sim``, the benches). ParameterError / ValueError say what is wrong."""
    overrides = {**overrides_from_args(table, params_files, assignments), **(given or {})}
    return declare_settings(ParameterStore(overrides), table, task_defaults)


class NodeParameters:
    """A node's settings, in step with its parameters on the middleware.

    ``values``: the frozen settings; replaced (never changed) after every successful set.
    ``apply(old, new, changed)``: after a successful set, with the names that were set.
    """

    def __init__(self, node, table: Table, settings, system, apply=None):
        self.table, self.values, self.system = table, settings, system
        self._apply_fn = apply
        node.add_on_set_parameters_callback(self._check)
        node.add_post_set_parameters_callback(self._apply)

    def _candidate(self, changes: dict):
        return self.values.replace(**{k: v for k, v in changes.items() if k != "use_sim_time"})

    def _check(self, changes: dict):
        try:
            new = self._candidate(changes)
            self.table.check(new, self.system)
        except ValueError as exc:
            return False, str(exc)
        return True, ""

    def _apply(self, changes: dict) -> None:
        old, self.values = self.values, self._candidate(changes)
        if self._apply_fn is not None:
            self._apply_fn(old, self.values, set(changes))
