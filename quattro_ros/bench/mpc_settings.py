"""The MPC settings a bench starts from: mpc_node's parameter table, read as the node reads it.

``--params-file FILE`` (repeatable) and ``-p NAME:=VALUE`` give the base settings of every MPC a bench
builds, read and checked as ``quattro sim`` reads and checks them (``nodes.parameters.settings_from_args``:
a name mpc_node does not declare, a wrong type, a value out of range or a refused combination is refused
with the node's own message); a task file's ``mpc:`` comes first, as on the graph. The bench's own
configurations (its solvers, derivative providers, models, variants) are set over the base: a ``-p`` of a
parameter the bench sets itself is refused (it would change nothing), a params file's value for one is
overridden (a graph's file names them all). mpc_node's parameters that only act on the graph
(``rate_hz``, ``stale_timeout``, ``record_path``) are checked and have nothing to act on.

A variant ``name:key=value,...`` (``bench.mujoco_tf``) names mpc_node parameters and goes through the same
table (:func:`assignments`).
"""
from __future__ import annotations

from quattro_ros.systems import InputError


def add_arguments(p, what: str = "of every MPC the suite builds") -> None:
    p.add_argument("--params-file", action="append", default=[], metavar="FILE",
                   help=f"a ROS params file of the graph (config/<system>.yaml, an overlay; repeatable, later files "
                        f"win): mpc_node's parameters as the base settings {what}, read and checked as the node "
                        "reads and checks them; the bench's own configurations are set over them")
    p.add_argument("-p", dest="params", action="append", default=[], metavar="NAME:=VALUE",
                   help="one of mpc_node's parameters, as the node takes it (wins over --params-file)")


def parameter_text(args) -> str:
    """The ``--params-file`` and ``-p`` of ``args`` as a command line's tail ('' for none)."""
    return "".join(f" --params-file {f}" for f in args.params_file) + "".join(f" -p {a}" for a in args.params)


def assignments(texts, what: str) -> dict:
    """``{name: value}`` of ``key=value`` texts, read as ``-p key:=value`` (a name mpc_node does not declare
    is refused; the values' types, ranges and choices are checked where settings are made of them)."""
    from quattro_ros.nodes.mpc_node import PARAMETERS
    from quattro_ros.nodes.parameters import overrides_from_args

    texts = list(texts)
    bad = [t for t in texts if "=" not in t]
    if bad:
        raise InputError(f"{what}: {bad[0]!r} is not key=value")
    try:
        return overrides_from_args(PARAMETERS, (), [t.replace("=", ":=", 1) for t in texts])
    except ValueError as exc:
        raise InputError(f"{what}: {exc}") from None


def node_settings(system_name: str, params_files=(), params=(), given: dict | None = None,
                  owned: dict | None = None):
    """``(settings, overrides)``: mpc_node's settings for ``system_name`` (a built-in system's name or a task
    file's path) from ``--params-file`` and ``-p`` (``params_files``, ``params``), then ``given`` (``{name: value}``, the bench's
    own), with the node's checks; ``overrides``: the names the files, ``-p`` and ``given`` set.

    ``owned``: ``{parameter: the bench's flag or configuration that sets it}``; a ``-p`` of one is refused.
    InputError says what is wrong, in the node's words."""
    from quattro_ros.nodes.mpc_node import PARAMETERS
    from quattro_ros.nodes.parameters import overrides_from_args, settings_from_args

    try:
        named = overrides_from_args(PARAMETERS, (), params)
        if "system" in named:
            raise InputError("the system is the bench's --system(s), not a -p")
        clash = sorted(set(named) & set(owned or {}))
        if clash:
            raise InputError(f"-p {clash[0]}: the bench sets mpc_node's {clash[0]} itself ({owned[clash[0]]})")
        overrides = {**overrides_from_args(PARAMETERS, params_files, params), **(given or {})}
        overrides.pop("system", None)
        settings, _ = settings_from_args(PARAMETERS, params_files, params, task_defaults=True,
                                         given={**(given or {}), "system": system_name})
    except ValueError as exc:         # ParameterError, a node's rule: what the node would say
        raise InputError(str(exc)) from None
    return settings, overrides


def mpc_keywords(settings, overrides) -> dict:
    """``make_mpc``'s keywords (all but the system and the solver) for mpc_node's ``settings``; the
    ``reference`` by name (:func:`build`); the fpga parameters as backend options where ``overrides`` names
    one (else the backend's own defaults)."""
    from quattro_ros.tools.sim import mpc_options

    return mpc_options(settings, fpga=any(k.startswith("fpga_") for k in overrides))


def base_keywords(system_name: str, args, owned: dict | None = None) -> dict:
    """The base ``make_mpc`` keywords of ``system_name``'s MPCs (:func:`node_settings`, :func:`mpc_keywords`)."""
    return mpc_keywords(*node_settings(system_name, args.params_file, args.params, owned=owned))


def build(system, solver: str, base: dict, **own):
    """``make_mpc(system, solver, ...)`` with the bench's ``own`` keywords over ``base``; (mpc, notes)."""
    from quattro_ros.assembly.factory import make_mpc, make_reference

    kw = {**base, **own}
    if isinstance(kw.get("reference"), str):
        kw["reference"] = make_reference(system, kw["reference"])
    return make_mpc(system, solver, **kw)
