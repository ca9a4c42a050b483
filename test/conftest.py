"""Settings every test process needs before anything is imported, and the fixtures several folders share."""
import os
import signal
import time

import pytest

from quattro_ros.tools.executors import RAY_LOCAL_ONLY

# A test's Ray (and the executor's) stays on loopback: no test sends traffic to any other address.
os.environ.setdefault(*RAY_LOCAL_ONLY)


@pytest.fixture()
def mpc_node(monkeypatch):
    """``start(**params)`` -> an MpcNode in this process with those ROS parameters (DDS middleware, a domain
    on which no participant answered); destroyed after the test."""
    pytest.importorskip("cyclonedds")
    from quattro_ros.tools.launch import pick_free_domain
    monkeypatch.setenv("ROS_DOMAIN_ID", str(pick_free_domain()))  # nothing else to talk to, even on this machine
    monkeypatch.setenv("QUATTRO_MIDDLEWARE", "dds")
    from quattro_ros.nodes.mpc_node import MpcNode

    nodes = []

    def start(**params):
        node = MpcNode(argv=["--ros-args"] + [a for k, v in params.items() for a in ("-p", f"{k}:={v}")])
        nodes.append(node)
        return node

    yield start
    for node in nodes:
        node.node.destroy()


# ---------------------------------------------------------------- no process outlives its test module
_LEFT_RUNNING: list[tuple[str, int, str]] = []       # (module, pid, command line) killed at a module's end


def _descendants() -> dict[int, str]:
    """{pid: command line} of the live (not zombie) processes below this one (Linux /proc; {} elsewhere)."""
    parent, cmdline = {}, {}
    try:
        entries = os.listdir("/proc")
    except OSError:
        return {}
    for entry in entries:
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                stat = f.read()
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace").strip()
        except OSError:
            continue
        state, ppid = stat[stat.rindex(")") + 2:].split()[:2]
        if state != "Z":
            parent[int(entry)], cmdline[int(entry)] = int(ppid), cmd
    me, found = os.getpid(), {}
    for pid in parent:
        p, seen = parent[pid], set()
        while p > 1 and p not in seen:
            if p == me:
                found[pid] = cmdline[pid]
                break
            seen.add(p)
            p = parent.get(p, 0)
    return found


@pytest.fixture(autouse=True, scope="module")
def _no_process_outlives_its_module(request):
    """Kills what a test module started and left running (node processes, children of children), after a
    2 s grace, and names it in the summary: a leftover process loads the machine for every later module,
    whose cross-process and timing-sensitive tests then fail there and nowhere else (issue 27)."""
    before = set(_descendants())
    yield
    deadline = time.monotonic() + 2.0
    while True:
        left = {pid: cmd for pid, cmd in _descendants().items() if pid not in before}
        if not left or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    for pid, cmd in left.items():
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            continue
        _LEFT_RUNNING.append((request.node.nodeid, pid, cmd))


def pytest_terminal_summary(terminalreporter):
    if _LEFT_RUNNING:
        terminalreporter.section("processes left running at the end of their test module (killed)")
        for module, pid, cmd in _LEFT_RUNNING:
            terminalreporter.write_line(f"{module}: pid {pid}: {cmd[:200]}")
