"""Topic names and the message type each carries (the graph of DESIGN.md).

Relative names resolve against the node's namespace (one per robot, e.g.
``/cartpole``); ``/clock`` and ``/diagnostics`` are absolute.

| topic | type | from -> to |
|---|---|---|
| ``state`` | JointState (cart-pole) / Odometry (quadrotor) | sim -> mpc, blender |
| ``mpc/command`` | Float64MultiArray | mpc -> plain-array clients (the blender reads ``mpc/solution``) |
| ``mpc/cost`` | Float64 (J of the last solve) | mpc -> blender |
| ``mpc/solution`` | JointState: ``effort`` = the solve's first control per actuator, ``header.stamp`` = the stamp of the state it answers | mpc -> blender |
| ``command`` | Float64MultiArray (force / 4 thrusts) | blender -> sim |
| ``reset`` | Float64MultiArray, label ``state`` (n values; empty = the sim's ``initial_state``) | user -> sim |
| ``reference`` | Float64MultiArray, label ``reference`` (n values, our state order) | user -> mpc, blender |
| ``mpc/predicted_path`` | nav_msgs/Path (quadrotor positions over the horizon) | mpc -> rviz |
| ``/clock`` | rosgraph_msgs/Clock | sim -> nodes run with ``use_sim_time:=true`` |
| ``/diagnostics`` | DiagnosticArray | every node |
"""
from __future__ import annotations

from dataclasses import dataclass

from . import qos as _qos

STATE = "state"
MPC_COMMAND = "mpc/command"
MPC_COST = "mpc/cost"
MPC_SOLUTION = "mpc/solution"
COMMAND = "command"
RESET = "reset"
REFERENCE = "reference"
PREDICTED_PATH = "mpc/predicted_path"
CLOCK = "/clock"
DIAGNOSTICS = "/diagnostics"
PARAMETER_EVENTS = "/parameter_events"

JOINT_STATE = "sensor_msgs/JointState"
ODOMETRY = "nav_msgs/Odometry"
FLOAT64 = "std_msgs/Float64"
FLOAT64_MULTI_ARRAY = "std_msgs/Float64MultiArray"
PATH = "nav_msgs/Path"
CLOCK_TYPE = "rosgraph_msgs/Clock"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/DiagnosticArray"

STATE_TYPES = {"cartpole": JOINT_STATE, "quadrotor": ODOMETRY}
COMMAND_LABELS = {"cartpole": "force", "quadrotor": "thrust"}
ACTUATORS = {"cartpole": ("cart_force",), "quadrotor": ("thrust1", "thrust2", "thrust3", "thrust4")}   # MJCF names


@dataclass(frozen=True)
class Topic:
    name: str
    type_key: str
    qos: _qos.QoS


def state_topic(system: str) -> Topic:
    """The ``state`` topic of a system (``cartpole`` or ``quadrotor``)."""
    if system not in STATE_TYPES:
        raise ValueError(f"unknown system '{system}', expected one of {sorted(STATE_TYPES)}")
    return Topic(STATE, STATE_TYPES[system], _qos.STATE)


GRAPH = {
    MPC_COMMAND: Topic(MPC_COMMAND, FLOAT64_MULTI_ARRAY, _qos.COMMAND),
    MPC_COST: Topic(MPC_COST, FLOAT64, _qos.COST),
    MPC_SOLUTION: Topic(MPC_SOLUTION, JOINT_STATE, _qos.COMMAND),
    COMMAND: Topic(COMMAND, FLOAT64_MULTI_ARRAY, _qos.COMMAND),
    RESET: Topic(RESET, FLOAT64_MULTI_ARRAY, _qos.RESET),
    REFERENCE: Topic(REFERENCE, FLOAT64_MULTI_ARRAY, _qos.REFERENCE),
    PREDICTED_PATH: Topic(PREDICTED_PATH, PATH, _qos.PATH),
    CLOCK: Topic(CLOCK, CLOCK_TYPE, _qos.CLOCK_PUB),
    DIAGNOSTICS: Topic(DIAGNOSTICS, DIAGNOSTIC_ARRAY, _qos.DIAGNOSTICS),
}
