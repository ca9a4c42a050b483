"""`ros2 launch quattro_ros quadrotor.launch.py`: the quadrotor graph (sim, MPC, blender) in namespace /quadrotor.

All three nodes read config/quadrotor.yaml from the package's share directory; its keys
(`/**/sim_node`, ...) match the nodes in any namespace. Override on the command line, e.g.
`ros2 launch quattro_ros quadrotor.launch.py sim_mode:=lockstep mpc_wait:=0.5`.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

SYSTEM = "quadrotor"


def generate_launch_description():
    config = os.path.join(get_package_share_directory("quattro_ros"), "config", f"{SYSTEM}.yaml")
    sim_mode = LaunchConfiguration("sim_mode")
    inference_backend = LaunchConfiguration("inference_backend")

    def node(executable, overrides=None):
        return Node(package="quattro_ros", executable=executable, name=executable, namespace=SYSTEM,
                    parameters=[config] + ([overrides] if overrides else []), output="screen")

    return LaunchDescription([
        DeclareLaunchArgument("sim_mode", default_value="realtime", description="realtime or lockstep"),
        DeclareLaunchArgument("inference_backend", default_value="torch",
                              description="torch, onnxruntime or fpga"),
        DeclareLaunchArgument("mpc_wait", default_value="0.0",
                              description="blender: wall s to wait for the MPC's answer (0.5 with lockstep)"),
        node("sim_node", {"sim_mode": sim_mode}),
        node("mpc_node", {"inference_backend": inference_backend}),
        node("blender_node", {"mpc_wait": LaunchConfiguration("mpc_wait")}),
    ])
