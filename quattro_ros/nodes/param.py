"""``Param``: one row of a node's parameter table.

A module of its own: ``scheduling`` makes the ``realtime_priority`` row, and ``common``, whose
``run_main`` calls ``scheduling``, would otherwise be imported by it in turn.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Param:
    """One ROS parameter: its default fixes the type (ROS static typing)."""

    name: str
    default: object
    description: str
    read_only: bool = False
    choices: tuple | None = None
    value_range: tuple | None = None
