"""``quattro launch SYSTEM``: the command line of :class:`~quattro_ros.tools.launch.graph.Graph`."""
from __future__ import annotations

import json
import signal
import sys
import time

import numpy as np

from quattro_ros.tools.launch.graph import DEFAULT_DURATION, Graph
from quattro_ros.tools.launch.routing import LaunchError


def configure(p) -> None:
    from quattro_ros.systems import SYSTEMS
    p.add_argument("system", metavar="SYSTEM",
                   help=f"{' or '.join(SYSTEMS)}, or the path of a task file (a robot from its MJCF or URDF)")
    p.add_argument("--duration", type=float, default=DEFAULT_DURATION,
                   help=f"simulated seconds (default {DEFAULT_DURATION:g}; 0 = until Ctrl-C)")
    p.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    p.add_argument("-p", dest="params", action="append", default=[], metavar="NAME:=VALUE",
                   help="parameter override for every node declaring NAME (NODE:NAME:=VALUE for one node)")
    p.add_argument("--json", action="store_true", help="print only the JSON summary on stdout")
    p.add_argument("--log-dir", default=None, help="where the nodes' logs go (default: a temp folder)")
    p.add_argument("--start-timeout", type=float, default=120.0, help="wall s for the graph to start")


def _status_line(graph: Graph) -> str:
    t, X = graph.trajectory(graph.sim_time() - 1e-9)
    err = float(np.linalg.norm(X[-1] - graph.reference_states(t[-1:])[0])) if len(t) else float("nan")
    mpc = graph.diag("mpc_node")
    return (f"t={graph.sim_time():7.2f} s  |x-ref|={err:.4f}  solve {mpc.get('solve_ms_p50', '?')} ms p50 "
            f"({mpc.get('solve_ms_p99', '?')} p99)  solver {mpc.get('solver', '?')}  backend "
            f"{mpc.get('backend', '?')}  blender {graph.diag('blender_node').get('mode', '?')}")


def run(args) -> int:
    try:
        graph = Graph(args.system, args.mode, args.params, args.duration, log_dir=args.log_dir)
    except (LaunchError, FileNotFoundError) as exc:
        print(f"quattro launch: error: {exc}", file=sys.stderr)
        return 2

    def on_term(*_):
        raise KeyboardInterrupt
    old_term = signal.signal(signal.SIGTERM, on_term)
    status, interrupted, error = 0, False, None
    tty = sys.stderr.isatty()
    try:
        graph.start()
        print(f"quattro launch: {args.system} ({args.mode}) on ROS domain {graph.domain_id}, namespace "
              f"{graph.namespace}, logs in {graph.log_dir}", file=sys.stderr)
        graph.wait_for(lambda: graph.sim_time() >= 0, args.start_timeout, "the first state")
        last = 0.0
        while True:
            ended = graph.poll()
            if ended:
                sim_done = ended.get("sim_node") == 0 and len(ended) == 1
                if not sim_done:
                    error = ended
                    status = 3
                break
            if time.monotonic() - last >= 0.5:
                last = time.monotonic()
                print(("\r" if tty else "") + _status_line(graph), end="" if tty else "\n", file=sys.stderr,
                      flush=True)
            time.sleep(0.05)
        time.sleep(0.3)   # the last diagnostics
    except KeyboardInterrupt:
        interrupted, status = True, 130
    except RuntimeError as exc:    # a node died while starting, or the start timed out
        error, status = str(exc), 3
    finally:
        if tty:
            print(file=sys.stderr)
        summary = graph.summary() if graph.monitor else {}
        graph.stop()
        signal.signal(signal.SIGTERM, old_term)
    summary = {**summary, **{k: v for k, v in graph.summary().items() if k in ("nodes", "crashed")}}
    summary["interrupted"] = interrupted
    if error:
        summary["error"] = error if isinstance(error, str) else f"node(s) exited early: {error}"
        for node in (error if isinstance(error, dict) else {}):
            print(f"--- {node} exited with {error[node]}; last log lines:\n{graph.log_tail(node)}", file=sys.stderr)
    if status == 0 and not summary.get("success"):
        status = 1
    if args.json:
        print(json.dumps(summary, default=float))
    else:
        print(json.dumps(summary, indent=2, default=float))
    return status
