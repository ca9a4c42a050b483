"""``quattro launch SYSTEM``: the sim / MPC / blender graph as three processes, no ROS needed.

    quattro launch cartpole [--duration S] [--mode realtime|lockstep] [-p name:=value ...] [--json]

Each node runs as its own process (``python -m`` of its module, the same
code as the ``sim_node`` / ``mpc_node`` / ``blender_node`` executables) in
its own process group, in namespace ``/SYSTEM`` on a random ROS domain id on
which no DDS participant answers (``ROS_DOMAIN_ID`` when set: used as is),
with ``config/SYSTEM.yaml`` as params file. ``-p name:=value`` goes
to every node that declares ``name`` (``-p mpc_node:name:=value`` to one);
an unknown name is an error. ``--mode lockstep`` also sets the blender's
``mpc_wait`` so that every command answers the MPC's solve of that state.

This process runs a monitor node on the same domain: it records ``state``,
``command`` and ``/diagnostics``, prints a status line (sim time, state
error, solve ms, backend) and, at the end, one JSON summary (``--json``:
only the JSON on stdout): success per ``quattro_ros.control.metrics``, final
error, solve statistics from the MPC's diagnostics, rejected messages, the
exit code of every node and whether any crashed. A node that dies is
reported with its exit code and ends the run (exit status 3). Ctrl-C,
SIGTERM or a crash stop every node: SIGTERM to its process group, SIGKILL
after a grace period; children also get SIGTERM if this process dies.

:class:`Graph` is the same machinery as a Python API (tests, benchmarks).
The package splits it by job: ``processes`` (supervision: process groups,
logs, exit codes, stop; the empty-domain probe), ``routing`` (which node
declares which parameter, ``-p`` to nodes), ``monitor`` (the observing node),
``summary`` (the run summary, from numbers), ``graph`` (:class:`Graph`, which
composes them) and ``command`` (this command line).
"""

from quattro_ros.tools.launch.command import configure, run
from quattro_ros.tools.launch.graph import DEFAULT_DURATION, LOCKSTEP_MPC_WAIT, Graph
from quattro_ros.tools.launch.monitor import MONITOR_KEEP, Monitor
from quattro_ros.tools.launch.processes import DOMAIN_PROBE_S, NodeProcesses, domain_participants, pick_free_domain
from quattro_ros.tools.launch.routing import (MODULES, NODES, LaunchError, derivatives_overlay, node_parameters,
                                              route_overrides)
from quattro_ros.tools.launch.summary import run_summary

__all__ = ["DEFAULT_DURATION", "DOMAIN_PROBE_S", "LOCKSTEP_MPC_WAIT", "MODULES", "MONITOR_KEEP", "NODES", "Graph",
           "LaunchError", "Monitor", "NodeProcesses", "configure", "derivatives_overlay", "domain_participants",
           "node_parameters",
           "pick_free_domain", "route_overrides", "run", "run_summary"]
