"""Fixtures of the topic-level tests: real node processes talking DDS on loopback.

Every graph gets a private random ROS domain id. Graphs run in lockstep unless
a test is about realtime, so what they do does not depend on the machine's load.
The ``middleware`` parameter runs each case on the DDS middleware and, where rclpy
is importable, on rclpy.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from model_fixture import train_tiny_cartpole  # noqa: E402
from quattro_ros.middleware import rclpy_status  # noqa: E402

_used: set[int] = set()
HAVE_RCLPY, RCLPY_MISSING = rclpy_status()
MIDDLEWARES = [pytest.param("dds", id="dds"),
               pytest.param("rclpy", id="rclpy", marks=pytest.mark.skipif(not HAVE_RCLPY, reason=RCLPY_MISSING))]


def fresh_domain() -> int:
    """A random domain id not used by this session and on which no participant answers (another
    pytest run or benchmark on this machine may be using some)."""
    from quattro_ros.tools.launch import pick_free_domain
    d = pick_free_domain(exclude=_used)
    _used.add(d)
    return d


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Keep each phase's report on the item (``item.rep_call``) for fixtures that react to failures."""
    outcome = yield
    rep = outcome.get_result()
    setattr(item, f"rep_{rep.when}", rep)


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory) -> Path:
    """A tiny cart-pole checkpoint (horizon 30, prompt 5) trained here from synthetic data."""
    return train_tiny_cartpole(tmp_path_factory.mktemp("tiny_cartpole"))


@pytest.fixture(scope="session")
def graph_factory(tmp_path_factory):
    """``make(system, mode, params, duration, middleware)`` -> a started Graph, stopped at session end."""
    from quattro_ros.tools.launch import Graph

    graphs = []

    def make(system, mode="lockstep", params=(), duration=0.0, middleware="dds", start=True, params_file=True):
        g = Graph(system, mode, list(params), duration, domain_id=fresh_domain(),
                  log_dir=tmp_path_factory.mktemp(f"{system}_logs"), middleware=middleware, params_file=params_file)
        graphs.append(g)
        return g.start() if start else g

    yield make
    for g in graphs:
        g.stop()


def theta_max(graph, since: float) -> float:
    t, X = graph.trajectory(since)
    return float(np.max(np.abs(X[:, 2]))) if len(t) else float("inf")


def diag_int(graph, node: str, key: str, default: int = 0) -> int:
    try:
        return int(graph.diag(node)[key])
    except (KeyError, ValueError):
        return default
