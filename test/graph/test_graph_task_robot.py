"""A task robot (MJCF + task file) on the graph: the whole graph from a path, and the MPC and blender
fitted to a ros2_control stack by remapping alone, with this test playing ``joint_state_broadcaster``
(``/joint_states``, joints in another order and one the task lacks) and a ``forward_command_controller``
(``/arm_controller/commands`` in that controller's joint order)."""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from graph_helpers import MIDDLEWARES, diag_int, fresh_domain

sys.path.insert(0, str(Path(__file__).parent.parent / "sim"))
from task_fixtures import ARM, PENDULUM, write_task  # noqa: E402

PENDULUM_TASK = {"goal": {"keyframe": "up"}, "start": {"keyframe": "tilted"}, "horizon": 30,
                 "control_period": 0.02, "weights": {"qpos": {"swing": 10.0}, "qvel": 0.1, "ctrl": 0.01},
                 "success": {"state_error": 0.02, "hold_s": 0.5}}
ARM_TASK = {"goal": {"qpos": [0.5, -0.4]}, "start": {"qpos": [0.0, 0.0]}, "horizon": 30, "control_period": 0.02,
            "weights": {"qpos": 10.0, "qvel": 0.1, "ctrl": 0.01}, "success": {"state_error": 0.02, "hold_s": 0.5}}


@pytest.mark.parametrize("middleware", MIDDLEWARES)
def test_the_graph_runs_a_robot_from_its_task_file(graph_factory, tmp_path, middleware):
    path = write_task(tmp_path, PENDULUM, PENDULUM_TASK)
    g = graph_factory(str(path), "lockstep", params=["solver:=ilqr"], middleware=middleware)
    try:
        assert g.namespace == "/task"
        g.wait_sim_time(3.0, 120.0)
        s = g.summary()
    finally:
        g.stop()
    assert s["success"], s
    assert s["final_state_error"] < 0.02
    assert diag_int(g, "mpc_node", "solves") > 60           # of 150 periods (diagnostics come once a second)
    assert all(v == 0 for v in s["rejected"].values()), s["rejected"]


def _fake_ros2_control(domain_id, system, controller_joints, periods):
    """Steps the task's own plant: publishes /joint_states (shuffled, plus a joint the task lacks),
    waits for each command on /arm_controller/commands, applies it in the controller's joint order."""
    from quattro_msgs_py import qos, topics
    from quattro_msgs_py.conversions import set_stamp
    from quattro_ros import middleware as mw
    from sim_bridge.physics import Physics

    node = mw.create_node("fake_ros2_control", argv=[], domain_id=domain_id, implementation="dds")
    commands = []
    node.create_subscription(topics.FLOAT64_MULTI_ARRAY, "/arm_controller/commands",
                             lambda msg: commands.append(list(msg.data)), qos.COMMAND)
    pub = node.create_publisher(topics.JOINT_STATE, "/joint_states", qos.STATE)
    sim = Physics(system)
    sim.reset(system.start)
    every = round(system.control_period / sim.timestep)
    order = [system.joint_names.index(j) for j in controller_joints]      # controller index -> actuator
    states = []
    try:
        deadline = time.monotonic() + 120.0
        while not pub.subscriber_nodes() >= {"/arm/mpc_node", "/arm/blender_node"}:
            assert time.monotonic() < deadline, "the controllers never subscribed to /joint_states"
            node.spin_once(0.05)
        node.spin_once(0.3)
        for k in range(periods):
            qpos, qvel = sim.data.qpos, sim.data.qvel
            msg = node.types.JointState()
            set_stamp(msg.header.stamp, k * system.control_period)
            msg.name = ["elbow", "gripper", "shoulder"]                       # any order, one extra joint
            msg.position = [float(qpos[1]), 0.01, float(qpos[0])]
            msg.velocity = [float(qvel[1]), 0.0, float(qvel[0])]
            msg.effort = []
            before = len(commands)
            pub.publish(msg)
            wait = time.monotonic() + 5.0
            while len(commands) == before and time.monotonic() < wait:
                node.spin_once(0.01)
            assert len(commands) > before, f"no command for state {k}"
            u = np.empty(system.m)
            u[order] = commands[-1]
            sim.apply(u)
            sim.step(every)
            states.append(sim.state())
    finally:
        node.destroy()
    return np.array(states)


@pytest.mark.parametrize("middleware", MIDDLEWARES)
def test_mpc_and_blender_fit_a_ros2_control_stack_by_remapping(tmp_path, middleware):
    from quattro_ros.assembly.factory import resolve_system
    from quattro_ros.tools.launch.processes import NodeProcesses

    path = write_task(tmp_path, ARM, ARM_TASK)
    system = resolve_system(str(path))
    domain = fresh_domain()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1", QUATTRO_MIDDLEWARE=middleware)
    procs = NodeProcesses(("mpc_node", "blender_node"), tmp_path, env)
    common = ["--ros-args", "-r", "__ns:=/arm", "-p", f"system:={path}", "-r", "state:=/joint_states"]
    procs.start("mpc_node", [sys.executable, "-m", "quattro_ros.nodes.mpc_node", *common, "-p", "solver:=ilqr"])
    procs.start("blender_node", [sys.executable, "-m", "quattro_ros.nodes.blender_node", *common,
                                 "-r", "command:=/arm_controller/commands", "-p", "mpc_wait:=0.5",
                                 "-p", "command_joints:=[elbow, shoulder]"])
    try:
        X = _fake_ros2_control(domain, system, ["elbow", "shoulder"], periods=100)
    finally:
        procs.stop()
    err = np.linalg.norm(X[-25:] - system.x_goal, axis=1)
    assert err.max() < 0.02, (err.max(), X[-1])
    assert "rejected" not in procs.log_tail("blender_node", 50)


REACH_TASK = {"goal": {"qpos": [0.0, 0.0]}, "start": {"qpos": [0.3, 0.5]}, "horizon": 30, "control_period": 0.02,
              "weights": {"qpos": 0.001, "qvel": 0.01, "ctrl": 0.01},
              "residuals": [{"sensor": "hand_pos", "weight": 100.0, "target": [0.3, 0.45, 0.0]}],
              "success": {"residual": 0.01, "hold_s": 0.5}}


@pytest.mark.parametrize("middleware", MIDDLEWARES)
def test_the_hand_follows_a_target_given_on_the_reference_topic(graph_factory, tmp_path, middleware):
    from quattro_msgs_py import conversions as cv, qos, topics
    from quattro_ros import middleware as mw
    from sim_bridge.residuals import SensorResiduals

    path = write_task(tmp_path, ARM, REACH_TASK)
    g = graph_factory(str(path), "lockstep", params=["solver:=ilqr"], middleware=middleware)
    user = mw.create_node("user", namespace=g.namespace, argv=[], domain_id=g.domain_id, implementation="dds")
    pub = user.create_publisher(topics.FLOAT64_MULTI_ARRAY, topics.REFERENCE, qos.REFERENCE)
    moved = [0.55, -0.2, 0.0]
    try:
        g.wait_sim_time(2.0, 120.0)
        wrong = cv.array_to_multiarray(user.types, [0.1, 0.2], "targets")        # two values for a 3-D target
        pub.publish(wrong)
        pub.publish(cv.array_to_multiarray(user.types, moved, "targets"))
        user.spin_once(0.2)
        t_moved = g.sim_time()
        g.wait_sim_time(t_moved + 3.0, 120.0)
        t, X = g.trajectory(t_moved + 2.0)
    finally:
        user.destroy()
        g.stop()
    hand = SensorResiduals(g.system_description).sensors(X)
    assert np.linalg.norm(hand - moved, axis=1).max() < 0.01, hand[-1]
    assert diag_int(g, "mpc_node", "rejected_total") == 1, g.diag("mpc_node")       # the malformed one
