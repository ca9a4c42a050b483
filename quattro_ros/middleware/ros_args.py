"""The ROS 2 command line, parsed in pure Python (no rcl needed).

Understood after ``--ros-args`` (until ``--`` or the end; ``--ros-args`` may
appear again):

- ``-p NAME:=VALUE`` / ``--param``: a parameter override; ``-p NODE:NAME:=VALUE``
  only for the node called NODE. VALUE is YAML-typed as in ROS: ``1`` int,
  ``1.0`` / ``1e-3`` float, ``true`` bool, ``[1.0, 2.0]`` list, else string.
- ``--params-file FILE``: ROS parameter YAML, ``<node key>: {ros__parameters: {...}}``.
  Node keys are fully qualified names (``/cartpole/mpc_node``; a key without a
  leading slash is taken as absolute, as rcl does), nested namespace keys
  (``cartpole: {mpc_node: {ros__parameters: ...}}``), or wildcards: ``*`` is
  one name token, ``**`` any number (``/**``, ``/**/mpc_node``). Nested
  parameter maps become dotted names (``a: {b: 1}`` -> ``a.b``).
- ``-r __ns:=/x``, ``-r __node:=y`` (``__name``), ``-r FROM:=TO`` topic remaps,
  each optionally prefixed with ``NODE:``.
- ``--log-level LEVEL`` (also ``NAME:=LEVEL``, applied to all).
- Flags without a value (``--enable-rosout-logs`` etc.) are accepted and ignored.

Precedence (lowest first): wildcard file entries, exact file entries (each in
file order, files in command-line order), then ``-p``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

import yaml

_FLAGS_WITHOUT_VALUE = {
    "--enable-rosout-logs", "--disable-rosout-logs", "--enable-stdout-logs", "--disable-stdout-logs",
    "--enable-external-lib-logs", "--disable-external-lib-logs",
}
_FLAGS_WITH_VALUE = {"-e", "--enclave", "--log-config-file"}


class RosArgsError(ValueError):
    """A malformed ROS argument, with the offending text."""


class _RosYamlLoader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e-3`` (no dot) as a float, like rcl's YAML parser."""


_RosYamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def parse_value(text: str):
    """YAML-type one ``-p`` value: ``'1'`` -> 1, ``'1.0'`` -> 1.0, ``'true'`` -> True, ``'[1, 2.5]'`` -> [1.0, 2.5]."""
    try:
        value = yaml.load(text, Loader=_RosYamlLoader)
    except yaml.YAMLError:
        return text
    if value is None:
        return text
    return _normalize(value, text)


def _normalize(value, where: str):
    """ROS parameter types only: bool, int, float, str and homogeneous lists of them."""
    if isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, list):
        if all(isinstance(v, bool) for v in value) or all(isinstance(v, str) for v in value):
            return value
        if all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            return value
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return [float(v) for v in value]  # a mix of ints and floats is a double array
        raise RosArgsError(f"parameter value {where!r}: a list must hold only bools, ints, floats or strings")
    raise RosArgsError(f"parameter value {where!r}: unsupported type {type(value).__name__}")


@dataclass
class RosArgs:
    """What the ROS part of a command line asked for."""

    node_name: str | None = None
    namespace: str | None = None
    remaps: list[tuple[str | None, str, str]] = field(default_factory=list)   # (node or None, from, to)
    params: list[tuple[str | None, str, object]] = field(default_factory=list)  # (node or None, name, value)
    params_files: list[str] = field(default_factory=list)
    log_level: str | None = None
    user_args: list[str] = field(default_factory=list)   # everything outside --ros-args


def _split_assignment(text: str, flag: str) -> tuple[str | None, str, str]:
    if ":=" not in text:
        raise RosArgsError(f"{flag} expects NAME:=VALUE, got {text!r}")
    left, value = text.split(":=", 1)
    node, _, name = left.rpartition(":")
    if not name:
        raise RosArgsError(f"{flag} {text!r}: empty name")
    return (node or None), name, value


def parse_ros_args(argv) -> RosArgs:
    """Parse a full argv (``sys.argv[1:]``, or with the program name: it is kept as a user arg)."""
    out = RosArgs()
    argv = list(argv or [])
    i, in_ros = 0, False
    while i < len(argv):
        arg = argv[i]
        if arg == "--ros-args":
            in_ros = True
        elif not in_ros:
            out.user_args.append(arg)
        elif arg == "--":
            in_ros = False
        elif arg in _FLAGS_WITHOUT_VALUE:
            pass
        elif arg in {"-p", "--param", "-r", "--remap", "--params-file", "--log-level"} | _FLAGS_WITH_VALUE:
            if i + 1 >= len(argv):
                raise RosArgsError(f"{arg} expects a value")
            value = argv[i + 1]
            i += 1
            if arg in ("-p", "--param"):
                node, name, text = _split_assignment(value, arg)
                out.params.append((node, name, parse_value(text)))
            elif arg in ("-r", "--remap"):
                node, src, dst = _split_assignment(value, arg)
                if src == "__ns":
                    if not dst.startswith("/"):
                        raise RosArgsError(f"namespace remap {value!r}: the namespace must be absolute")
                    out.namespace = dst
                elif src in ("__node", "__name"):
                    out.node_name = dst
                else:
                    out.remaps.append((node, src, dst))
            elif arg == "--params-file":
                out.params_files.append(value)
            elif arg == "--log-level":
                out.log_level = value.split(":=")[-1].lower()
        else:
            raise RosArgsError(f"unknown ROS argument {arg!r} (after --ros-args)")
        i += 1
    return out


def _flatten(prefix: str, params: dict, into: dict, where: str) -> None:
    for key, value in params.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict):
            _flatten(name, value, into, where)
        else:
            into[name] = _normalize(value, f"{where}: {name}")


def load_params_file(path: str) -> list[tuple[str, dict]]:
    """ROS params YAML -> ``[(node pattern, {param: value})]`` in file order."""
    try:
        with open(path, encoding="utf-8") as f:
            doc = yaml.load(f, Loader=_RosYamlLoader)
    except OSError as exc:
        raise RosArgsError(f"cannot read params file {path!r}: {exc}") from None
    except yaml.YAMLError as exc:
        raise RosArgsError(f"params file {path!r} is not valid YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise RosArgsError(f"params file {path!r}: expected a mapping of node names to "
                           "{{ros__parameters: ...}}")
    entries: list[tuple[str, dict]] = []

    def walk(path_tokens: list[str], node: dict):
        for key, value in node.items():
            if key == "ros__parameters":
                if not isinstance(value, dict):
                    raise RosArgsError(f"params file {path!r}: ros__parameters of "
                                       f"{'/'.join(path_tokens)!r} is not a mapping")
                flat: dict = {}
                _flatten("", value, flat, path)
                pattern = "/" + "/".join(t for p in path_tokens for t in str(p).split("/") if t)
                entries.append((pattern, flat))
            elif isinstance(value, dict):
                walk(path_tokens + [str(key)], value)
            else:
                raise RosArgsError(f"params file {path!r}: under {'/'.join(path_tokens + [str(key)])!r} "
                                   "expected a nested mapping ending in ros__parameters")

    walk([], doc)
    return entries


def node_pattern_matches(pattern: str, fqn: str) -> bool:
    """``/**``, ``/**/mpc_node``, ``/cartpole/*`` or an exact name, against a fully qualified node name."""
    pat = [t for t in pattern.split("/") if t]
    name = [t for t in fqn.split("/") if t]

    def match(p, n):
        if not p:
            return not n
        if p[0] == "**":
            return any(match(p[1:], n[k:]) for k in range(len(n) + 1))
        return bool(n) and (p[0] == "*" or p[0] == n[0]) and match(p[1:], n[1:])

    return match(pat, name)


def parameter_overrides(args: RosArgs, fqn: str) -> dict:
    """All overrides that apply to the node ``fqn``, by the precedence in the module docstring."""
    node_name = fqn.rsplit("/", 1)[-1]
    wildcard, exact = [], []
    for path in args.params_files:
        for pattern, params in load_params_file(path):
            if node_pattern_matches(pattern, fqn):
                (wildcard if "*" in pattern else exact).append(params)
    result: dict = {}
    for params in wildcard + exact:
        result.update(params)
    for node, name, value in args.params:
        if node is None or node in (node_name, fqn):
            result[name] = value
    return result


def topic_remaps(args: RosArgs, node_name: str) -> dict[str, str]:
    """``{from: to}`` of the topic remaps that apply to ``node_name``."""
    return {src: dst for node, src, dst in args.remaps if node is None or node == node_name}


_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def fully_qualified_name(namespace: str, node_name: str) -> str:
    """``("/cartpole", "mpc_node")`` -> ``"/cartpole/mpc_node"``; ``("/", "x")`` -> ``"/x"``."""
    return namespace.rstrip("/") + "/" + node_name


def resolve_name(name: str, namespace: str, node_name: str, remaps: dict[str, str] | None = None) -> str:
    """A topic or service name -> fully qualified (``~`` = the node's own name), remaps applied."""
    namespace = "/" + namespace.strip("/") if namespace.strip("/") else "/"
    base = namespace.rstrip("/")

    def expand(n: str) -> str:
        if n.startswith("~"):
            n = f"{base}/{node_name}" + n[1:]
        elif not n.startswith("/"):
            n = f"{base}/{n}"
        return n

    full = expand(name)
    for src, dst in (remaps or {}).items():
        if expand(src) == full:
            full = expand(dst)
            break
    tokens = full.strip("/").split("/")
    if full.endswith("/") or not all(_TOKEN.match(t) for t in tokens) or "__" in full:
        raise ValueError(f"invalid ROS name {name!r} (resolved to {full!r}): tokens must be letters, digits "
                         "and single underscores, not starting with a digit")
    return full
