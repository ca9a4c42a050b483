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
    """``make(system, mode, params, duration, middleware)`` -> a started Graph, stopped when the test that
    made it ends (``keep=True``: by its owner, a module fixture; at the latest at session end).

    A graph left running loads the machine for every later test: a lockstep graph with ``duration=0``
    runs its three nodes flat out, and its monitor takes the GIL in this process hundreds of times a
    second. Two quadrotor graphs per middleware once ran through the rest of the suite that way, and the
    cross-process middleware tests after them timed out (issue 27)."""
    from quattro_ros.tools.launch import Graph

    graphs, of_this_test = [], []

    def make(system, mode="lockstep", params=(), duration=0.0, middleware="dds", start=True, params_file=True,
             keep=False):
        g = Graph(system, mode, list(params), duration, domain_id=fresh_domain(),
                  log_dir=tmp_path_factory.mktemp(f"{Path(system).stem}_logs"), middleware=middleware,
                  params_file=params_file)
        graphs.append(g)
        if not keep:
            of_this_test.append(g)
        return g.start() if start else g

    def stop_this_tests_graphs():
        while of_this_test:
            of_this_test.pop().stop()

    make.stop_this_tests_graphs = stop_this_tests_graphs
    yield make
    for g in graphs:
        g.stop()


@pytest.fixture(autouse=True)
def _graphs_end_with_their_test(request):
    """Stops the graphs a test made (``graph_factory``) when it ends, passed or failed."""
    factory = request.getfixturevalue("graph_factory") if "graph_factory" in request.fixturenames else None
    yield
    if factory is not None:
        factory.stop_this_tests_graphs()
