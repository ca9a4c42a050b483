"""QoS profiles as plain data; each middleware maps them to its own QoS type.

Choices (why):

- ``state``, ``command``, ``mpc/command``, ``mpc/cost``: reliable, volatile,
  keep-last 10. Reliable so that lockstep simulation is deterministic (no
  state or command is silently lost); keep-last 10 so a slow subscriber loses
  nothing in a short burst yet never works through a long stale backlog.
  A reliable writer also serves best-effort readers (``ros2 topic echo`` with
  ``--qos-reliability best_effort``).
- ``/clock``: the publisher is reliable keep-last 1 (a reliable writer matches
  both reliable and best-effort readers); the subscription that
  ``use_sim_time`` creates is best-effort keep-last 1, as rclcpp/rclpy do, so
  it matches any clock publisher (simulators, ``ros2 bag play``).
- ``/diagnostics``: reliable, volatile, keep-last 10 (ROS's default profile).
- ``reference``, ``reset``: reliable, volatile, keep-last 1 (only the latest
  matters). Volatile on purpose: a transient-local subscriber would not match
  a volatile publisher such as ``ros2 topic pub``.
- ``mpc/predicted_path``: reliable, volatile, keep-last 1 (visualization).
- parameter events and services: reliable, volatile, keep-last 1000 (rclpy's
  ``qos_profile_parameter_events`` / ``qos_profile_services_default`` depth).
- ``ros_discovery_info``: reliable, transient-local, keep-last 1 (rmw's own).
"""
from __future__ import annotations

from dataclasses import dataclass

RELIABLE, BEST_EFFORT = "reliable", "best_effort"
VOLATILE, TRANSIENT_LOCAL = "volatile", "transient_local"


@dataclass(frozen=True)
class QoS:
    """reliability: ``reliable``|``best_effort``; durability: ``volatile``|``transient_local``;
    depth: keep-last history depth."""

    reliability: str = RELIABLE
    durability: str = VOLATILE
    depth: int = 10

    def __post_init__(self):
        if self.reliability not in (RELIABLE, BEST_EFFORT):
            raise ValueError(f"reliability must be '{RELIABLE}' or '{BEST_EFFORT}', got '{self.reliability}'")
        if self.durability not in (VOLATILE, TRANSIENT_LOCAL):
            raise ValueError(f"durability must be '{VOLATILE}' or '{TRANSIENT_LOCAL}', got '{self.durability}'")
        if int(self.depth) < 1:
            raise ValueError(f"depth must be >= 1, got {self.depth}")


def as_qos(qos) -> QoS:
    """Accept a :class:`QoS`, an int depth (reliable, volatile), or None (the default profile)."""
    if qos is None:
        return DEFAULT
    if isinstance(qos, QoS):
        return qos
    if isinstance(qos, int) and not isinstance(qos, bool):
        return QoS(depth=qos)
    raise TypeError(f"qos must be a quattro_msgs_py.qos.QoS or an int depth, got {type(qos).__name__}")


DEFAULT = QoS()
STATE = QoS(RELIABLE, VOLATILE, 10)
COMMAND = QoS(RELIABLE, VOLATILE, 10)
COST = QoS(RELIABLE, VOLATILE, 10)
REFERENCE = QoS(RELIABLE, VOLATILE, 1)
RESET = QoS(RELIABLE, VOLATILE, 1)
PATH = QoS(RELIABLE, VOLATILE, 1)
CLOCK_PUB = QoS(RELIABLE, VOLATILE, 1)
CLOCK_SUB = QoS(BEST_EFFORT, VOLATILE, 1)
DIAGNOSTICS = QoS(RELIABLE, VOLATILE, 10)
PARAMETER_EVENTS = QoS(RELIABLE, VOLATILE, 1000)
SERVICES = QoS(RELIABLE, VOLATILE, 1000)
DISCOVERY_INFO = QoS(RELIABLE, TRANSIENT_LOCAL, 1)
