"""Helpers of the topic-level tests, imported by name (``from graph_helpers import ...``): a module
called ``conftest`` is ambiguous when several test folders each have one."""
from __future__ import annotations

import numpy as np
import pytest

from quattro_ros.middleware import rclpy_status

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


def theta_max(graph, since: float) -> float:
    t, X = graph.trajectory(since)
    return float(np.max(np.abs(X[:, 2]))) if len(t) else float("inf")


def diag_int(graph, node: str, key: str, default: int = 0) -> int:
    try:
        return int(graph.diag(node)[key])
    except (KeyError, ValueError):
        return default
