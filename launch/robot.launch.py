"""`ros2 launch quattro_ros robot.launch.py task:=PATH`: any robot's graph (sim, MPC, blender) from its
task file and MJCF or URDF, in a namespace named after the task.

Override on the command line, e.g. `ros2 launch quattro_ros robot.launch.py task:=robots/pusher_reach.yaml
solver:=ilqr sim_mode:=lockstep mpc_wait:=0.5` (see quattro_ros/launch_description.py).
"""
from quattro_ros.launch_description import task_launch_description


def generate_launch_description():
    return task_launch_description()
