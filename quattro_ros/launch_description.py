"""The launch descriptions of launch/*.launch.py: sim, MPC and blender in one namespace.

`graph_launch_description(system)` is a built-in system's graph; `task_launch_description()` (behind
`robot.launch.py task:=PATH`) a task robot's, from its task file alone.

All three nodes read config/<system>.yaml from the package's share directory; its keys
(`/**/sim_node`, ...) match the nodes in any namespace. Launch arguments override
`sim_mode`, `inference_backend`, `derivatives` and the blender's `mpc_wait`; with
`derivatives:=mujoco` the MPC also reads config/<system>_mujoco.yaml (the solver settings
that serve that provider best), as `quattro launch -p derivatives:=mujoco` does. Imports ROS 2's launch
packages, so it is only for `ros2 launch`.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler, Shutdown
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def graph_launch_description(system: str) -> LaunchDescription:
    config = os.path.join(get_package_share_directory("quattro_ros"), "config", f"{system}.yaml")

    def node(executable, overrides, extra_files=()):
        return Node(package="quattro_ros", executable=executable, name=executable, namespace=system,
                    parameters=[config, *extra_files, overrides], output="screen")

    def mpc_node(context):
        derivatives = LaunchConfiguration("derivatives").perform(context)
        overlay = os.path.join(os.path.dirname(config), f"{system}_{derivatives}.yaml")
        return [node("mpc_node", {"inference_backend": LaunchConfiguration("inference_backend"),
                                  "derivatives": derivatives},
                     [overlay] if os.path.isfile(overlay) else [])]

    return LaunchDescription([
        DeclareLaunchArgument("sim_mode", default_value="realtime", description="realtime or lockstep"),
        DeclareLaunchArgument("inference_backend", default_value="torch",
                              description="torch, onnxruntime or fpga"),
        DeclareLaunchArgument("derivatives", default_value="analytic",
                              description="MPC derivatives: analytic, fd or mujoco (mujoco also reads config/<system>_mujoco.yaml)"),
        DeclareLaunchArgument("mpc_wait", default_value="0.0",
                              description="blender: wall s to wait for the MPC's answer (0.5 with lockstep)"),
        node("sim_node", {"sim_mode": LaunchConfiguration("sim_mode")}),
        OpaqueFunction(function=mpc_node),
        node("blender_node", {"mpc_wait": LaunchConfiguration("mpc_wait")}),
    ])


# Launch arguments are strings; these become the nodes' double parameters.
FLOAT_ARGUMENTS = ("duration", "mpc_wait")


def typed_argument(name: str, value: str):
    if name not in FLOAT_ARGUMENTS:
        return value
    try:
        return float(value)
    except ValueError:
        raise ValueError(f"launch argument {name}:={value!r} is not a number (seconds)") from None


def task_launch_description() -> LaunchDescription:
    """`ros2 launch quattro_ros robot.launch.py task:=PATH`: a robot from its MJCF and task file.

    The namespace is the task's name; every node gets `system:=<absolute task path>` and the task's
    own defaults (its `mpc:` settings), then the launch arguments.
    """
    def nodes(context):
        from quattro_ros.assembly.factory import resolve_system
        from quattro_ros.tools.launch.graph import ros_name

        task = resolve_system(LaunchConfiguration("task").perform(context))   # a bad task file fails here
        namespace = ros_name(task.name)

        def node(executable, *arguments):
            # An argument left empty is not passed: the node's default (the task's mpc:, if any) stands.
            given = {a: LaunchConfiguration(a).perform(context) for a in arguments}
            values = {k: typed_argument(k, v) for k, v in given.items() if v}
            return Node(package="quattro_ros", executable=executable, name=executable, namespace=namespace,
                        parameters=[{"system": task.task_path, **values}], output="screen")

        sim = node("sim_node", "sim_mode", "duration")
        # The graph ends with its plant: after `duration` simulated seconds (its last diagnostics and log
        # line give the missed periods), or when the simulator dies.
        return [sim, node("mpc_node", "solver", "inference_backend"), node("blender_node", "mpc_wait"),
                RegisterEventHandler(OnProcessExit(target_action=sim, on_exit=[Shutdown(reason="sim_node ended")]))]

    return LaunchDescription([
        DeclareLaunchArgument("task", description="path of the task file (a robot from its MJCF or URDF), or "
                              "the name of one the package ships (robots/<name>.yaml)"),
        DeclareLaunchArgument("sim_mode", default_value="", description="realtime (default) or lockstep"),
        DeclareLaunchArgument("solver", default_value="",
                              description="ilqr or ilqr_tf (default: the task's, else ilqr_tf; exact iLQR while "
                                          "the task has no trained model)"),
        DeclareLaunchArgument("inference_backend", default_value="", description="torch, onnxruntime or fpga"),
        DeclareLaunchArgument("mpc_wait", default_value="",
                              description="blender: wall s to wait for the MPC's answer (0.5 with lockstep)"),
        DeclareLaunchArgument("duration", default_value="",
                              description="simulated seconds to run, then end the launch (default: until Ctrl-C)"),
        OpaqueFunction(function=nodes),
    ])
