"""``quattro``: one command line for everything that runs without ROS.

Each subcommand lives in its own module exposing ``configure(parser)`` and
``run(args) -> int``; modules are imported only when their command runs, so
``quattro --help`` stays fast and a missing optional dependency only affects
the command that needs it.
"""
from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = {
    "sim": ("quattro_ros.tools.sim", "closed loop in MuJoCo without the ROS graph"),
    "bench": ("quattro_ros.bench.suites", "benchmark suites (results to JSON and BENCHMARKS.md)"),
    "collect": ("quattro_ros.tools.collect", "collect iLQR-in-MPC training data"),
    "train": ("quattro_ros.cli.train", "train a gain transformer from collected data"),
    "sweep": ("quattro_ros.tools.sweep", "train and measure a grid of transformers (ablation, prompt lengths)"),
    "export-onnx": ("quattro_ros.cli.export_onnx", "export a checkpoint to ONNX and check it against torch"),
    "export-hls": ("quattro_ros.cli.export_hls", "export a checkpoint to the HLS kernel's weights and config"),
    "launch": ("quattro_ros.tools.launch", "start the sim/MPC/blender graph as processes (no ROS needed)"),
    "param": ("quattro_ros.cli.param", "get, set or list a node's parameters over DDS"),
}


def join_vector_values(argv, options):
    """``--x0 -0.3,0,0.2,0`` -> ``--x0=-0.3,0,0.2,0``: argparse would take the value for an option."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] in options and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(prog="quattro", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        if argv and argv[0] not in ("-h", "--help"):
            parser.print_usage(sys.stderr)
            print(f"quattro: unknown command '{argv[0]}'; choose from {', '.join(COMMANDS)}", file=sys.stderr)
            return 2
        parser.print_help()
        return 0
    name = argv[0]
    module = importlib.import_module(COMMANDS[name][0])
    cmd_parser = argparse.ArgumentParser(prog=f"quattro {name}", description=COMMANDS[name][1])
    module.configure(cmd_parser)
    args = cmd_parser.parse_args(join_vector_values(argv[1:], getattr(module, "VECTOR_OPTIONS", ())))
    return int(module.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
