"""robot.launch.py's description, evaluated as `ros2 launch` would (needs ROS 2's launch packages)."""
from __future__ import annotations

import pytest

SKIP = ("ROS 2's launch packages cannot be imported (source a ROS 2 setup; a virtual environment needs their "
        "dependencies, e.g. lark, too)")
launch = pytest.importorskip("launch", reason=SKIP)
pytest.importorskip("launch_ros", reason=SKIP)

from launch.actions import OpaqueFunction, RegisterEventHandler  # noqa: E402
from launch.events.process import ProcessExited  # noqa: E402

from quattro_ros.launch_description import task_launch_description  # noqa: E402


def _actions(**arguments):
    """The actions robot.launch.py's OpaqueFunction returns for these launch arguments."""
    context = launch.LaunchContext()
    context.launch_configurations.update(arguments)       # as `ros2 launch ... name:=value` sets them
    description = task_launch_description()
    for entity in description.entities:
        if not isinstance(entity, OpaqueFunction):
            entity.visit(context)            # the DeclareLaunchArgument defaults of the others
    (function,) = [e for e in description.entities if isinstance(e, OpaqueFunction)]
    return function.execute(context)


def _parameters(node):
    """The node's parameters as name -> value (launch_ros keeps names, and text values, as substitutions)."""
    (params,) = node._Node__parameters

    def text(x):
        return "".join(t.text for t in x) if isinstance(x, tuple) else x
    return {text(k): text(v) for k, v in params.items()}


def test_duration_is_a_number_and_the_launch_ends_with_the_plant():
    actions = _actions(task="double_pendulum", duration="2.5", mpc_wait="0.5")
    nodes = {a.node_executable: a for a in actions if hasattr(a, "node_executable")}
    assert set(nodes) == {"sim_node", "mpc_node", "blender_node"}
    sim = _parameters(nodes["sim_node"])
    assert sim["duration"] == 2.5 and isinstance(sim["duration"], float)
    assert "robots/double_pendulum.yaml" in sim["system"]
    blender = _parameters(nodes["blender_node"])
    assert blender["mpc_wait"] == 0.5 and isinstance(blender["mpc_wait"], float)
    (handler,) = [a.event_handler for a in actions if isinstance(a, RegisterEventHandler)]

    def exited(node):
        return ProcessExited(action=node, name=node.node_executable, cmd=[], cwd=None, env=None, pid=1, returncode=0)
    assert handler.matches(exited(nodes["sim_node"]))
    assert not handler.matches(exited(nodes["mpc_node"]))


def test_an_argument_left_empty_is_not_passed():
    actions = _actions(task="double_pendulum")
    sim = [a for a in actions if getattr(a, "node_executable", None) == "sim_node"][0]
    assert "duration" not in _parameters(sim) and "system" in _parameters(sim)


def test_a_duration_that_is_no_number_is_a_clear_error():
    with pytest.raises(ValueError, match="duration:='soon' is not a number"):
        _actions(task="double_pendulum", duration="soon")
