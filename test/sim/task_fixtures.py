"""Small robots the task tests write: a pendulum on a hinge, a planar two-link arm with a tip
sensor, and a free-floating body with two thrusters; plus ``write_task`` for their task files."""
from __future__ import annotations

from pathlib import Path

import yaml

PENDULUM = """
<mujoco model="pendulum">
  <option timestep="0.01" integrator="RK4"/>
  <worldbody>
    <body name="link" pos="0 0 1">
      <joint name="swing" type="hinge" axis="0 1 0" damping="0.01"/>
      <geom type="capsule" fromto="0 0 0 0 0 0.5" size="0.03" mass="1"/>
      <site name="tip" pos="0 0 0.5"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="torque" joint="swing" ctrlrange="-8 8"/>
  </actuator>
  <sensor>
    <framepos name="tip_pos" objtype="site" objname="tip"/>
  </sensor>
  <keyframe>
    <key name="up" qpos="0"/>
    <key name="tilted" qpos="0.2"/>
  </keyframe>
</mujoco>
"""

ARM = """
<mujoco model="arm">
  <option timestep="0.01" gravity="0 0 0"/>
  <worldbody>
    <body name="upper">
      <joint name="shoulder" type="hinge" axis="0 0 1" damping="0.1"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.02" mass="0.5"/>
      <body name="lower" pos="0.4 0 0">
        <joint name="elbow" type="hinge" axis="0 0 1" damping="0.1"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="0.3"/>
        <site name="hand" pos="0.3 0 0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="m_shoulder" joint="shoulder" ctrlrange="-2 2"/>
    <motor name="m_elbow" joint="elbow" ctrlrange="-2 2"/>
  </actuator>
  <sensor>
    <framepos name="hand_pos" objtype="site" objname="hand"/>
  </sensor>
</mujoco>
"""

# A body floating in zero gravity with a free joint, a hinge-mounted flap and two body-fixed thrusters.
FLOATER = """
<mujoco model="floater">
  <option timestep="0.01" gravity="0 0 0"/>
  <worldbody>
    <body name="hull" pos="0 0 1">
      <freejoint name="base"/>
      <geom type="box" size="0.2 0.1 0.05" mass="1"/>
      <site name="aft" pos="-0.2 0 0"/>
      <site name="side" pos="0 0.1 0"/>
      <body name="flap" pos="0.2 0 0">
        <joint name="flap_hinge" type="hinge" axis="0 0 1" damping="0.05"/>
        <geom type="box" size="0.05 0.02 0.02" pos="0.05 0 0" mass="0.1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="push_x" site="aft" gear="1 0 0 0 0 0" ctrlrange="-1 1"/>
    <motor name="push_y" site="side" gear="0 1 0 0 0 0" ctrlrange="-1 1"/>
    <motor name="flap_motor" joint="flap_hinge" ctrlrange="-0.5 0.5"/>
  </actuator>
</mujoco>
"""

URDF = """<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"/>
  <link name="l1">
    <inertial><mass value="1"/><origin xyz="0 0 0.25"/><inertia ixx="0.02" iyy="0.02" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><cylinder radius="0.03" length="0.5"/></geometry></visual>
  </link>
  <link name="l2">
    <inertial><mass value="0.5"/><origin xyz="0 0 0.2"/><inertia ixx="0.01" iyy="0.01" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="10"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/><origin xyz="0 0 0.5"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="10"/>
  </joint>
</robot>
"""


def write_task(folder: Path, robot_xml: str, task: dict, robot_name: str = "robot.xml",
               task_name: str = "task.yaml") -> Path:
    """Write the robot file and a task file naming it; returns the task file's path."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / robot_name).write_text(robot_xml)
    path = folder / task_name
    path.write_text(yaml.safe_dump({"mjcf": robot_name, **task}, sort_keys=False))
    return path
