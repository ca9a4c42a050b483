"""The launch description shared by launch/*.launch.py: sim, MPC and blender in one namespace.

All three nodes read config/<system>.yaml from the package's share directory; its keys
(`/**/sim_node`, ...) match the nodes in any namespace. Launch arguments override
`sim_mode`, `inference_backend` and the blender's `mpc_wait`. Imports ROS 2's launch
packages, so it is only for `ros2 launch`.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def graph_launch_description(system: str) -> LaunchDescription:
    config = os.path.join(get_package_share_directory("quattro_ros"), "config", f"{system}.yaml")

    def node(executable, overrides):
        return Node(package="quattro_ros", executable=executable, name=executable, namespace=system,
                    parameters=[config, overrides], output="screen")

    return LaunchDescription([
        DeclareLaunchArgument("sim_mode", default_value="realtime", description="realtime or lockstep"),
        DeclareLaunchArgument("inference_backend", default_value="torch",
                              description="torch, onnxruntime or fpga"),
        DeclareLaunchArgument("mpc_wait", default_value="0.0",
                              description="blender: wall s to wait for the MPC's answer (0.5 with lockstep)"),
        node("sim_node", {"sim_mode": LaunchConfiguration("sim_mode")}),
        node("mpc_node", {"inference_backend": LaunchConfiguration("inference_backend")}),
        node("blender_node", {"mpc_wait": LaunchConfiguration("mpc_wait")}),
    ])
