"""Shared fixtures for the middleware tests: a private ROS domain per test, loopback only."""
import os
import select
import subprocess
import sys
import textwrap
import time

import pytest

_used: set[int] = set()


@pytest.fixture
def domain_id(monkeypatch) -> int:
    """A random ROS domain id (1..232) not used by another test of this session, nor configured in this
    process already (the graph tests' monitors configure domains of their own), on which no participant
    answered a probe (another pytest run or benchmark on this machine may be using some: DDS on loopback
    is machine-wide). The probe leaves the domain unconfigured, for a test's own configuration."""
    from quattro_ros.middleware.dds_domain import configured_domains
    from quattro_ros.tools.launch import pick_free_domain

    d = pick_free_domain(exclude=_used | configured_domains())
    _used.add(d)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(d))
    return d


READY_TIMEOUT_S = 120.0     # a child's start: Python, numpy, the package, Cyclone (~3 s idle, far more under load)


def _wait_ready(proc: subprocess.Popen, timeout: float) -> None:
    """Read the child's stdout up to its ``READY`` line, byte by byte from the pipe (nothing after it is
    buffered here, so ``communicate()`` still gets the rest)."""
    fd, line, deadline = proc.stdout.fileno(), b"", time.monotonic() + timeout
    while True:
        if line.endswith(b"\n"):
            if line.strip() == b"READY":
                return
            line = b""
        left = deadline - time.monotonic()
        ready, _, _ = select.select([fd], [], [], max(0.0, left))
        if not ready:
            proc.kill()
            raise AssertionError(f"the child process did not get ready within {timeout:g} s")
        byte = os.read(fd, 1)
        if not byte:
            proc.wait()
            raise AssertionError(f"the child process exited ({proc.returncode}) before it was ready; its stderr:\n"
                                 f"{proc.stderr.read()[-3000:]}")
        line += byte


@pytest.fixture
def python_process():
    """Start ``python -c SCRIPT`` (dedented) with extra env; killed at teardown if still running.

    The child inherits this process's environment (``ROS_DOMAIN_ID`` from ``domain_id``, and whatever
    Cyclone configuration this process uses), so both sides configure DDS alike. With ``ready=True``
    the script must print ``READY`` once its endpoints exist, and this returns only then: the test's
    own waits then count from a started child, not from a Python that is still importing."""
    procs = []

    def start(script: str, env: dict | None = None, ready: bool = False,
              timeout: float = READY_TIMEOUT_S) -> subprocess.Popen:
        full_env = dict(os.environ, **(env or {}))
        proc = subprocess.Popen([sys.executable, "-c", textwrap.dedent(script)], env=full_env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(proc)
        if ready:
            _wait_ready(proc, timeout)
        return proc

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
