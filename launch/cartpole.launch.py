"""`ros2 launch quattro_ros cartpole.launch.py`: the cartpole graph (sim, MPC, blender) in namespace /cartpole.

Override on the command line, e.g. `ros2 launch quattro_ros cartpole.launch.py sim_mode:=lockstep mpc_wait:=0.5`
(see quattro_ros/launch_description.py).
"""
from quattro_ros.launch_description import graph_launch_description


def generate_launch_description():
    return graph_launch_description("cartpole")
