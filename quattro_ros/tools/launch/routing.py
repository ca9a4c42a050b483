"""Parameter routing: which node declares which parameter, and ``-p`` assignments to the nodes."""
from __future__ import annotations

NODES = ("sim_node", "mpc_node", "blender_node")
MODULES = {"sim_node": "quattro_ros.nodes.sim_node", "mpc_node": "quattro_ros.nodes.mpc_node",
           "blender_node": "quattro_ros.nodes.blender_node"}


class LaunchError(ValueError):
    """A bad launch request (unknown parameter, system, mode...)."""


def node_parameters() -> dict[str, set[str]]:
    """``{node: names of the parameters it declares}`` from the nodes' PARAMETERS tables."""
    from importlib import import_module
    out = {}
    for node, module in MODULES.items():
        out[node] = {p.name for p in import_module(module).PARAMETERS} | {"use_sim_time"}
    return out


def route_overrides(assignments, nodes=NODES) -> dict[str, list[str]]:
    """``["name:=value", "mpc_node:name:=value"]`` -> ``{node: ["name:=value", ...]}``."""
    declared = node_parameters()
    routed = {n: [] for n in nodes}
    for text in assignments:
        if ":=" not in text:
            raise LaunchError(f"-p expects name:=value (or node:name:=value), got {text!r}")
        name, _, value = text.partition(":=")
        target = None
        if ":" in name:
            target, _, name = name.partition(":")
            if target not in routed:
                raise LaunchError(f"-p {text}: unknown node {target!r}; nodes: {', '.join(nodes)}")
        if name == "system":
            raise LaunchError("the system is the launch argument (quattro launch cartpole|quadrotor), not a -p")
        takers = [target] if target else [n for n in nodes if name in declared[n]]
        if not takers or (target and name not in declared[target]):
            known = ", ".join(f"{n}: {' '.join(sorted(declared[n]))}" for n in nodes)
            raise LaunchError(f"no node declares parameter {name!r} (-p {text}); declared: {known}")
        for n in takers:
            routed[n].append(f"{name}:={value}")
    return routed


def derivatives_overlay(system: str, mpc_overrides):
    """``config/<system>_<derivatives>.yaml`` where ``-p derivatives:=...`` (among ``mpc_overrides``, the
    MPC's routed ``name:=value``) names a provider that has one (the defaults that serve that provider
    best, e.g. iLQR-TF with MuJoCo), else None."""
    from quattro_ros.paths import data_dir
    chosen = [a.partition(":=")[2] for a in mpc_overrides if a.startswith("derivatives:=")]
    if not chosen:
        return None
    path = data_dir("config") / f"{system}_{chosen[-1]}.yaml"
    return path if path.is_file() else None
