"""``realtime_priority``: SCHED_FIFO for the nodes on the safety path (sim_node, blender_node).

On a loaded machine a node at normal priority may wait several milliseconds for a
core after its state arrives; at 100 Hz that is a missed period. The MPC is left
at normal priority on purpose: its solves are long, and the blender's LQR covers
for it when it is late. Linux only; it needs CAP_SYS_NICE or an rtprio limit
(``ulimit -r``, ``/etc/security/limits.conf``). Without them the node logs why
and runs with normal scheduling, as ros2_control's controller manager does.
"""
from __future__ import annotations

import os
import sys

from quattro_ros.nodes.common import Param

# Low among real-time priorities: above every normal process, below the kernel's and any RT driver's.
DEFAULT_PRIORITY = 10

PARAM = Param("realtime_priority", DEFAULT_PRIORITY, "SCHED_FIFO priority (1-98) of every thread of this node, so "
              "that a busy CPU cannot delay its answer (0 = normal scheduling; needs CAP_SYS_NICE or an rtprio "
              "limit, else a warning and normal scheduling)", read_only=True, value_range=(0, 98, 1))


def apply_realtime_priority(priority: int, log) -> int:
    """Put every thread of this process (those made later inherit it) under SCHED_FIFO at
    ``priority``; returns the priority in force (0 when off or refused, with the reason logged)."""
    if priority <= 0:
        return 0
    if sys.platform != "linux":
        log.warning(f"realtime_priority {priority}: SCHED_FIFO is set only on Linux; normal scheduling")
        return 0
    try:
        for tid in os.listdir("/proc/self/task"):
            try:
                os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:     # a thread that ended after the listing
                pass
    except PermissionError as exc:
        log.warning(f"realtime_priority {priority}: {exc.strerror}; running with normal scheduling (allow it "
                    f"with CAP_SYS_NICE, or an rtprio limit of at least {priority}: ulimit -r, limits.conf)")
        return 0
    log.info(f"SCHED_FIFO priority {priority} on all threads")
    return priority
