"""Fixtures of the topic-level tests: real node processes talking DDS on loopback.

Every graph gets a private random ROS domain id. Graphs run in lockstep unless
a test is about realtime, so what they do does not depend on the machine's load.
The ``middleware`` parameter runs each case on the DDS middleware and, where rclpy
is importable, on rclpy.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from graph_helpers import fresh_domain  # noqa: E402
from model_fixture import train_tiny_cartpole  # noqa: E402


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
                  log_dir=tmp_path_factory.mktemp(f"{Path(system).stem}_logs"), middleware=middleware,
                  params_file=params_file)
        graphs.append(g)
        return g.start() if start else g

    yield make
    for g in graphs:
        g.stop()
