"""Settings every test process needs before anything is imported, and the fixtures several folders share."""
import os
import random

import pytest

from quattro_ros.tools.executors import RAY_LOCAL_ONLY

# A test's Ray (and the executor's) stays on loopback: no test sends traffic to any other address.
os.environ.setdefault(*RAY_LOCAL_ONLY)


@pytest.fixture()
def mpc_node(monkeypatch):
    """``start(**params)`` -> an MpcNode in this process with those ROS parameters (DDS middleware, a domain
    of its own); destroyed after the test."""
    pytest.importorskip("cyclonedds")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(random.randint(150, 232)))  # nothing else to talk to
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
