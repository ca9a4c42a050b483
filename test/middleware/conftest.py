"""Shared fixtures for the middleware tests: a private ROS domain per test, loopback only."""
import os
import random
import subprocess
import sys
import textwrap

import pytest

_used: set[int] = set()


@pytest.fixture
def domain_id(monkeypatch) -> int:
    """A random ROS domain id (1..232) not used by another test of this session, nor configured in this
    process already (the graph tests' probes configure domains of their own)."""
    from quattro_ros.middleware.dds_domain import configured_domains

    rng = random.SystemRandom()
    while True:
        d = rng.randint(1, 232)
        if d not in _used and d not in configured_domains():
            _used.add(d)
            break
    monkeypatch.setenv("ROS_DOMAIN_ID", str(d))
    return d


@pytest.fixture
def python_process():
    """Start ``python -c SCRIPT`` (dedented) with extra env; killed at teardown if still running."""
    procs = []

    def start(script: str, env: dict | None = None) -> subprocess.Popen:
        full_env = dict(os.environ, **(env or {}))
        proc = subprocess.Popen([sys.executable, "-c", textwrap.dedent(script)], env=full_env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
