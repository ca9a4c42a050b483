"""``realtime_priority``: every thread of the node under SCHED_FIFO where allowed, a warning where not."""
from __future__ import annotations

import json
import logging
import os
import subprocess
import sys

import pytest

from quattro_ros.nodes import scheduling

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="SCHED_FIFO is Linux only")

# In a child process: the test process must not itself become real-time.
CHILD = """
import json, logging, os, threading, time
from quattro_ros.nodes.scheduling import apply_realtime_priority
stop = threading.Event()
worker = threading.Thread(target=stop.wait)          # a thread that exists before the call
worker.start()
records = []
log = logging.getLogger("child"); log.addHandler(logging.Handler()); log.handlers[0].emit = records.append
got = apply_realtime_priority(7, log)
later = threading.Thread(target=stop.wait)           # and one made after it: inherits the policy
later.start()
policies = {t: os.sched_getscheduler(int(t)) for t in os.listdir("/proc/self/task")}
import gc
frozen = gc.get_freeze_count()
from quattro_ros.nodes.scheduling import drop_realtime_priority
drop_realtime_priority()                             # on the way out
after = [os.sched_getscheduler(int(t)) for t in os.listdir("/proc/self/task")]
stop.set()
print(json.dumps({"got": got, "policies": list(policies.values()), "fifo": os.SCHED_FIFO,
                  "other": os.SCHED_OTHER, "after_drop": after, "frozen": frozen,
                  "warnings": [r.getMessage() for r in records if r.levelno >= logging.WARNING]}))
"""


def test_every_thread_runs_fifo_or_the_node_says_why_not():
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=60, check=True)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(r["policies"]) >= 3
    if r["got"] == 7:
        assert all(p == r["fifo"] for p in r["policies"]) and not r["warnings"]
    else:                           # no CAP_SYS_NICE and no rtprio limit here
        assert r["got"] == 0 and all(p != r["fifo"] for p in r["policies"])
        assert "normal scheduling" in r["warnings"][0]
    # the set-up's objects are out of the collector's full passes, and the way out is at normal priority
    assert r["frozen"] > 1000
    assert all(p == r["other"] for p in r["after_drop"])


class _Lines(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.lines = []

    def emit(self, record):
        self.lines.append(record.getMessage())


def test_a_refusal_is_a_warning_not_an_error(monkeypatch):
    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    monkeypatch.setattr(scheduling.gc, "freeze", lambda: None)     # not this test process's objects
    # A handler of its own on the logger: ROS 2's launch package, once imported by an earlier test, makes new
    # loggers that do not reach pytest's capture on the root logger.
    log, lines = logging.getLogger("test_scheduling"), _Lines()
    log.addHandler(lines)
    try:
        assert scheduling.apply_realtime_priority(10, log) == 0
    finally:
        log.removeHandler(lines)
    assert any("Operation not permitted" in line and "rtprio" in line for line in lines.lines), lines.lines


def test_zero_leaves_scheduling_alone(monkeypatch):
    monkeypatch.setattr(os, "sched_setscheduler", lambda *a: pytest.fail("must not be called"))
    assert scheduling.apply_realtime_priority(0, logging.getLogger("x")) == 0
