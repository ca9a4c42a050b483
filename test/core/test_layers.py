"""The floor plan, read from the imports: each floor imports only the floors below it.

Every module of the repository's Python packages is parsed with ``ast`` (no
import runs); every ``import`` and ``from ... import``, also those inside
functions, is resolved to a module name and checked against ``FLOORS``. The
same floors are drawn in the README's "Architecture" section.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# Bottom up. A module may import its own floor and every floor below it.
FLOORS = [
    # the package's version, where its files are, a markdown table, building a native library into a cache
    ("quattro_ros", "quattro_ros.paths", "quattro_ros.markdown", "quattro_ros.shared_library"),
    ("quattro_ros.systems",),                        # descriptions, dynamics, Jacobians (numpy, numba)
    ("quattro_ros.control",),                        # iLQR, LQR, the blend law, MPC
    ("quattro_ros.network",),                        # the transformer and its checkpoints (torch)
    ("quattro_ros.inference", "quattro_ros.peers"),  # gain predictors by name; the peer solvers
    ("sim_bridge",),                                 # MuJoCo plant, models, state maps
    ("quattro_ros.assembly",),                       # builds MPCs, predictors, references, policies
    ("quattro_msgs_py",),                            # the graph's contract: topics, QoS, types, conversions
    ("quattro_ros.middleware",),                     # the only code that touches rclpy or DDS
    ("quattro_ros.nodes",),                          # sim, MPC, blender nodes
    ("quattro_ros.learning", "quattro_ros.evaluation"),  # training; measurements of a predictor
    ("quattro_ros.tools", "quattro_ros.launch_description", "launch"),  # sim, collect, sweep, launch
    ("quattro_ros.bench",),                          # every benchmark suite
    ("quattro_ros.cli", "hls"),                      # the `quattro` command, hls/cycle_model.py
]
PACKAGES = ("quattro_ros", "quattro_msgs_py", "sim_bridge", "hls", "launch")
CONTROL_CORE = ("quattro_ros.systems", "quattro_ros.control")
CORE_FORBIDDEN = ("rclpy", "rcl_interfaces", "cyclonedds", "mujoco", "torch", "launch", "launch_ros",
                  "sim_bridge", "quattro_msgs_py")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            out[module_name(path)] = path
    return out


def imports(name: str, path: Path) -> list[tuple[int, str]]:
    """(line, imported module) for every import in the file, relative ones resolved."""
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            found.append((node.lineno, target))
            # ``from pkg import module``: the module is what is imported
            found += [(node.lineno, f"{target}.{alias.name}") for alias in node.names
                      if (ROOT / Path(*f"{target}.{alias.name}".split("."))).with_suffix(".py").exists()]
    return found


def within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def floor_of(name: str) -> int | None:
    best, floor = -1, None
    for i, prefixes in enumerate(FLOORS):
        for prefix in prefixes:
            if within(name, prefix) and len(prefix) > best:
                best, floor = len(prefix), i
    return floor


ALL = modules()


def test_every_module_has_a_floor():
    assert len(ALL) > 50
    lost = [m for m in ALL if floor_of(m) is None]
    assert not lost, f"modules on no floor of FLOORS (add their package to a floor): {lost}"


def test_no_import_goes_up_a_floor():
    up = []
    for name, path in ALL.items():
        mine = floor_of(name)
        for line, target in imports(name, path):
            if target.split(".")[0] not in PACKAGES:
                continue
            theirs = floor_of(target)
            if theirs is not None and theirs > mine:
                up.append(f"{path.relative_to(ROOT)}:{line} ({FLOORS[mine][0]}, floor {mine}) imports "
                          f"{target} (floor {theirs})")
    assert not up, "imports that go up a floor:\n  " + "\n  ".join(up)


@pytest.mark.parametrize("core", CONTROL_CORE)
def test_control_core_imports_no_ros_dds_mujoco_or_torch(core):
    bad = []
    for name, path in ALL.items():
        if within(name, core):
            bad += [f"{path.relative_to(ROOT)}:{line} imports {target}" for line, target in imports(name, path)
                    if target.split(".")[0] in CORE_FORBIDDEN]
    assert not bad, "the control core must not know ROS, DDS, MuJoCo or torch:\n  " + "\n  ".join(bad)


def test_the_floors_are_what_the_readme_draws():
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("## Architecture"):]
    section = section[:section.index("\n## ", 4)]
    missing = [p for floor in FLOORS for p in floor if p not in ("quattro_ros", "launch", "hls")
               and p.replace('.', '/') not in section]
    assert not missing, f"README's Architecture section does not name {missing}"


def test_only_the_middleware_touches_ros_or_dds():
    """rclpy and Cyclone DDS only in ``quattro_ros.middleware``; the one exception is the contract's
    IDL declarations of the wire types (``quattro_msgs_py.dds``: ``cyclonedds.idl``, no entity)."""
    bad = []
    for name, path in ALL.items():
        if within(name, "quattro_ros.middleware"):
            continue
        for line, target in imports(name, path):
            if target.split(".")[0] in ("rclpy", "rcl_interfaces", "cyclonedds") and not (
                    name == "quattro_msgs_py.dds" and within(target, "cyclonedds.idl")):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    assert not bad, "ROS or DDS outside the middleware:\n  " + "\n  ".join(bad)


def resolved(target: str) -> str | None:
    """The module of ours that an import of ``target`` runs: itself, or the package a name is taken from."""
    while target and target not in ALL:
        target = target.rpartition(".")[0]
    return target or None


def import_graph(group=lambda module: module) -> dict[str, set[str]]:
    """``{importer: imported}`` over our modules, every import counted (also those inside functions).

    A module's import of its own package (``from . import x``) is left out: Python has begun running
    the package's ``__init__`` before any of its modules, so that arrow closes no circle."""
    graph: dict[str, set[str]] = {group(name): set() for name in ALL}
    for name, path in ALL.items():
        for _line, target in imports(name, path):
            target = resolved(target)
            if target is None or target == name or name.startswith(target + "."):
                continue
            if group(target) != group(name):
                graph[group(name)].add(group(target))
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The groups of nodes that reach each other (strongly connected components of more than one)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def package_of(module: str) -> str:
    """``quattro_ros.bench.tf`` -> ``quattro_ros.bench``; ``sim_bridge.task`` -> ``sim_bridge``."""
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "quattro_ros" and len(parts) > 1 else parts[0]


def test_circles_find_a_circle():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert circles({"a": {"b"}, "b": set()}) == []


def test_no_module_imports_itself_through_others():
    """No circle of imports between modules (the floors allow one within a floor): a module that needs
    another's helper and is needed by it takes the helper from a module below both."""
    found = circles(import_graph())
    assert not found, "modules that import each other, through these circles:\n  " + "\n  ".join(map(str, found))


def test_no_package_imports_itself_through_others():
    """No circle between packages either (``quattro_ros.tools`` -> ``quattro_ros.bench`` -> ``quattro_ros.tools``):
    the helpers two packages share sit on a floor below both."""
    found = circles(import_graph(package_of))
    assert not found, "packages that import each other, through these circles:\n  " + "\n  ".join(map(str, found))
