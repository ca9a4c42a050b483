"""The graph as users run it: the three nodes started by hand without the params file (no
``use_sim_time``, every default), and ROS 2 command-line tools joining and leaving beside a running
graph. Both middlewares; the ``ros2`` CLI cases need a sourced ROS 2 (skipped with the reason otherwise).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest
from graph_helpers import MIDDLEWARES, diag_int, theta_max

from quattro_ros.middleware.loopback import ensure_cyclonedds_uri

START_S = 120.0
TILTED = "sim_node:initial_state:=[0.1, 0.0, 0.15, 0.0]"


@pytest.mark.parametrize("middleware", MIDDLEWARES)
@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_nodes_by_hand_without_params_file(graph_factory, middleware, mode):
    g = graph_factory("cartpole", mode, params=[], middleware=middleware, params_file=False)
    try:
        g.wait_sim_time(5.0, START_S)
        s = g.summary()
    finally:
        g.stop()              # a realtime graph left running would load the machine for the later tests
    assert s["success"] and s["pole_up_within_5s"], s
    solves = diag_int(g, "mpc_node", "solves")
    assert solves > (100 if mode == "lockstep" else 20), s          # the MPC solves: no silent hold
    assert diag_int(g, "mpc_node", "stale_states") == 0, g.diag("mpc_node")
    assert diag_int(g, "blender_node", "to_blend") >= 1, g.diag("blender_node")


@pytest.mark.parametrize("middleware", MIDDLEWARES)
def test_the_sim_waits_for_its_controllers_not_for_any_state_reader(graph_factory, middleware):
    """Readers that join early (``ros2 topic echo``, a monitor) must not start the plant while the MPC
    is still warming up: until it subscribes, only the blender's LQR would act."""
    from quattro_msgs_py import qos, topics
    from quattro_ros import middleware as mw

    g = graph_factory("cartpole", "realtime", params=[TILTED], middleware=middleware, start=False)
    g.start(nodes=("sim_node", "blender_node"))
    early = mw.create_node("early_reader", namespace=g.namespace, argv=[], domain_id=g.domain_id,
                           implementation="dds")
    seen = []
    early.create_subscription(topics.JOINT_STATE, topics.STATE, seen.append, qos.STATE)
    try:
        g.wait_for(lambda: "mpc_node to subscribe" in g.log_tail("sim_node"), 60,
                   "the simulator to say it waits for the MPC")
        early.spin_once(0.5)
        assert not seen and not g.monitor.states, "the plant started without its MPC"
        assert "/cartpole/early_reader" in g.log_tail("sim_node")        # it sees the reader, and waits on
        g.start_node("mpc_node")
        g.wait_sim_time(5.0, START_S)
        s = g.summary()
    finally:
        early.destroy()
        g.stop()
    assert s["success"] and s["pole_up_within_5s"], s
    assert diag_int(g, "mpc_node", "stale_states") == 0, g.diag("mpc_node")


def _cli_env(graph) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(graph.domain_id))
    ensure_cyclonedds_uri(env)                 # the graph's own loopback configuration, nothing off-host
    return env


def _run_all(commands, env, timeout=90.0):
    procs = [subprocess.Popen(c, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for c in commands]
    out = []
    for c, p in zip(commands, procs):
        try:
            text, _ = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            text, _ = p.communicate()
        out.append((c, p.returncode, text))
    return out


def _tools_beside(graph, commands, rounds=3):
    graph.wait_sim_time(0.05, START_S)
    t0 = graph.sim_time()
    env = _cli_env(graph)
    results = []
    for _ in range(rounds):                    # tools join and leave while the pole comes up
        results += _run_all(commands, env)
    graph.wait_sim_time(graph.sim_time() + 1.0, 60)
    graph.stop()
    for c, code, text in results:
        assert code == 0, (c, text[-2000:])
    assert theta_max(graph, t0) < 0.2
    assert diag_int(graph, "mpc_node", "stale_states") == 0 or graph.summary()["success"]
    return results


@pytest.mark.parametrize("middleware", MIDDLEWARES)
def test_parameter_clients_and_observers_beside_a_realtime_graph(graph_factory, middleware):
    """Processes that create participants, discover the graph, call its parameter services and leave
    (this package's own clients: no ROS 2 needed)."""
    g = graph_factory("cartpole", "realtime", params=[TILTED], middleware=middleware)
    quattro = [sys.executable, "-m", "quattro_ros.cli", "param"]
    _tools_beside(g, [quattro + ["get", "/cartpole/mpc_node", "solver"],
                      quattro + ["list", "/cartpole/blender_node"],
                      quattro + ["set", "/cartpole/blender_node", "eps_high", "1.0"]])


@pytest.mark.skipif(shutil.which("ros2") is None, reason="the ros2 command line is not on PATH (no ROS 2 sourced)")
@pytest.mark.parametrize("middleware", MIDDLEWARES)
def test_ros2_cli_beside_a_realtime_graph(graph_factory, middleware):
    g = graph_factory("cartpole", "realtime", params=[TILTED], middleware=middleware)
    results = _tools_beside(g, [["ros2", "node", "list", "--no-daemon"],
                                ["ros2", "topic", "echo", "--once", "--no-daemon", "/cartpole/state"],
                                ["ros2", "param", "get", "--no-daemon", "/cartpole/mpc_node", "solver"],
                                ["ros2", "param", "set", "--no-daemon", "/cartpole/blender_node", "eps_high", "1.0"]])
    listed = next(text for c, _, text in results if c[1] == "node")
    assert {"/cartpole/sim_node", "/cartpole/mpc_node", "/cartpole/blender_node"} <= set(listed.split())
    assert "ilqr" in next(text for c, _, text in results if c[1] == "param" and c[2] == "get")
