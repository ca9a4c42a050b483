"""``realtime_priority``: SCHED_FIFO for the nodes on the safety path (sim_node, blender_node).

On a loaded machine a node at normal priority may wait several milliseconds for a
core after its state arrives; at 100 Hz that is a missed period. The MPC is left
at normal priority on purpose: its solves are long, and the blender's LQR covers
for it when it is late. Linux only; it needs CAP_SYS_NICE or an rtprio limit
(``ulimit -r``, ``/etc/security/limits.conf``). Without them the node logs why
and runs with normal scheduling, as ros2_control's controller manager does.

Real-time priority is for the control loop only. Before a node takes it, its
set-up's objects (modules, models, the middleware: ~150,000 of them, alive as
long as the process) are frozen out of Python's cyclic collector: a full
collection over them took 70 to 430 ms, a core held at real-time priority for
that long. And a node gives it up (:func:`drop_realtime_priority`) before it
tears down: on two cores, the teardown of another graph's simulator and
blender at SCHED_FIFO (200 to 300 ms of CPU each, both at once) held this
graph's blender, at the same priority, off the CPU for 100 to 200 ms.
"""
from __future__ import annotations

import gc
import os
import sys

from quattro_ros.nodes.param import Param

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
    gc.collect()
    gc.freeze()          # later collections pass over the objects made since, not the whole set-up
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


def drop_realtime_priority() -> None:
    """Every thread of this process back to normal scheduling (a node leaving its control loop: what it
    does on the way out, such as writing records or tearing the interpreter down, must not hold a core
    at real-time priority). Lowering needs no privilege; a no-op where nothing was raised."""
    if sys.platform != "linux":
        return
    try:
        tids = os.listdir("/proc/self/task")
    except OSError:
        return
    for tid in tids:
        try:
            if os.sched_getscheduler(int(tid)) in (os.SCHED_FIFO, os.SCHED_RR):
                os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))
        except (ProcessLookupError, PermissionError):
            pass
