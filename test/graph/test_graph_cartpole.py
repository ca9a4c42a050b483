"""Cart-pole over topics: stabilization (exact iLQR and iLQR-TF), determinism, backend swaps,
malformed input, a killed MPC node, and the wire format seen by an independent subscriber."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from graph_helpers import MIDDLEWARES, diag_int, fresh_domain, theta_max

from quattro_ros.control.metrics import evaluate_run
from quattro_ros.tools.launch import NODES

X0 = [0.3, 0.0, 0.4, 0.0]
START_S = 90.0          # wall s for a graph to start on a loaded machine
# The iLQR-TF graphs run the blender with its default thresholds (config/cartpole.yaml: eps_low 0.05,
# eps_high 1.0), as shipped. (They used to run it MPC-only, eps_high:=1e-6, because an earlier solver
# stopped early on predicted steps and the tiny model's plans then kept w near 1 without settling;
# control/ilqr.py now falls back to the exact pass when a predicted step does not lower the cost.)
TF_BLEND: list[str] = []
# iLQR-TF's predictions taken (not rejected for an exact pass) over a run from X0 on the tiny model (lockstep, no
# prediction budget, so the load does not change it): 348 of 354 before tf_confirm was on by default, 462 of 580
# and 537 of 682 since (a predicted stop the recycled pass does not confirm goes on, and more such solves end as
# "not converged after tf_max_predicted", a fallback); with the onnxruntime output negated, 232 of 527.
TAKEN_SHARE = 0.65


def settled(graph, since=-1.0) -> dict:
    t, X = graph.trajectory(since)
    return evaluate_run("cartpole", t - t[0], X, np.zeros_like(X))


@pytest.mark.parametrize("middleware", MIDDLEWARES)
def test_quattro_launch_realtime_exact_ilqr(middleware):
    """`quattro launch cartpole` (realtime, exact iLQR): the JSON says the pole came up within 5 s."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(fresh_domain()), QUATTRO_MIDDLEWARE=middleware)
    proc = subprocess.run([sys.executable, "-m", "quattro_ros.cli", "launch", "cartpole", "--duration", "5",
                           "--json", "-p", "solver:=ilqr"], env=env, capture_output=True, text=True,
                          timeout=150)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout)
    assert out["success"] and out["pole_up_within_5s"], out
    assert out["settle_time_s"] <= 5.0
    assert out["crashed"] == {} and out["states_received"] >= 400
    assert out["solve"]["solver"] == "ilqr" and out["solve"]["solves"] > 100
    assert out["solve"]["ms_p50"] > 0
    assert all(v == 0 for v in out["rejected"].values())
    assert all(n["exit_code"] == 0 for n in out["nodes"].values()), out["nodes"]


@pytest.mark.parametrize("middleware", MIDDLEWARES)
def test_ilqr_tf_fpga_at_launch_stabilizes_and_lockstep_is_deterministic(graph_factory, tiny_model, middleware):
    """Two lockstep runs, iLQR-TF on the fpga backend (cosim) set at launch: both stabilize and
    their state and command sequences, read off the topics, are identical."""
    params = ["solver:=ilqr_tf", "inference_backend:=fpga", "fpga_transport:=cosim", f"model_path:={tiny_model}",
              *TF_BLEND]
    graphs = [graph_factory("cartpole", "lockstep", params, duration=3.0, middleware=middleware) for _ in range(2)]
    for g in graphs:
        g.wait_for(lambda: g.exit_codes["sim_node"] == [0], START_S + 60, "the run to end")
        time.sleep(0.3)
    runs = []
    for g in graphs:
        t, X = g.trajectory()
        assert len(t) == 301 and t[0] == 0.0 and abs(t[-1] - 3.0) < 1e-9
        m = settled(g)
        assert m["success"], m
        mpc = g.diag("mpc_node")
        assert mpc["solver"] == "ilqr_tf" and mpc["backend"] == "fpga", mpc
        assert int(mpc["predicted_iterations"]) > 0
        assert diag_int(g, "sim_node", "timeouts") == 0
        runs.append((t, X, [c for c, _ in g.monitor.commands]))
    (t1, X1, U1), (t2, X2, U2) = runs
    assert np.array_equal(t1, t2)
    assert np.array_equal(X1, X2), np.abs(X1 - X2).max()
    assert U1 == U2


@pytest.fixture(scope="module", params=MIDDLEWARES)
def tf_graphs(request, graph_factory, tiny_model):
    """Builds the long-running lockstep cart-pole graph (iLQR-TF, onnxruntime set at launch) that the
    cases below share, and holds the current one."""
    def build():
        g = graph_factory("cartpole", "lockstep", ["solver:=ilqr_tf", "inference_backend:=onnxruntime",
                                                   f"model_path:={tiny_model}", *TF_BLEND], duration=0.0,
                          middleware=request.param, keep=True)      # shared by the module's cases
        g.wait_sim_time(0.0, START_S)
        return g
    holder = {"graph": None, "build": build}
    yield holder
    if holder["graph"] is not None:
        holder["graph"].stop()


@pytest.fixture
def tf_graph(request, tf_graphs):
    """The shared graph, if the previous case left it healthy; else a fresh one. A case that fails
    (or leaves a node dead) takes the graph with it, so its failure does not cascade into the next."""
    g = tf_graphs["graph"]
    if g is not None and (g.poll() or set(g.procs) != set(NODES)):
        g.stop()
        g = None
    if g is None:
        g = tf_graphs["graph"] = tf_graphs["build"]()
    yield g
    rep = getattr(request.node, "rep_call", None)
    if rep is None or not rep.passed:
        g.stop()
        tf_graphs["graph"] = None


def run_from(graph, x0, seconds=3.0, timeout=60.0) -> float:
    """Reset the plant to x0, run ``seconds`` of sim time; returns the sim time of the reset."""
    t_reset = graph.reset(x0, timeout)
    graph.wait_sim_time(t_reset + seconds, timeout)
    return t_reset


def upright(graph):
    """Put the pole near upright and let it settle (each case starts from a known state)."""
    t_reset = run_from(graph, [0.0, 0.0, 0.05, 0.0], seconds=1.5)
    assert theta_max(graph, t_reset + 1.0) < 0.02


def test_ilqr_tf_onnxruntime_at_launch_stabilizes(tf_graph):
    """The pole comes up, and it is the predictions that bring it: most are taken (an exact fallback after
    each rejected one would stabilize it too)."""
    counts = ("predicted_iterations", "fallbacks")
    before = {k: diag_int(tf_graph, "mpc_node", k) for k in counts}
    t_reset = run_from(tf_graph, X0)
    m = settled(tf_graph, t_reset)
    assert m["success"], m
    mpc = tf_graph.diag("mpc_node")
    assert mpc["backend"] == "onnxruntime" and mpc["solver"] == "ilqr_tf", mpc
    taken, rejected = (int(mpc[k]) - before[k] for k in counts)
    assert taken > 0 and taken / (taken + rejected) >= TAKEN_SHARE, (taken, rejected)


def test_runtime_backend_swaps(tf_graph, tiny_model):
    """onnxruntime -> fpga (cosim) -> torch through the parameter service, a failing load, an unknown name."""
    g = tf_graph
    ok, reason = g.set_param("mpc_node", "inference_backend", "tpu")
    assert not ok and "tpu" in reason and "onnxruntime" in reason, reason

    for backend, transport in (("fpga", "cosim"), ("torch", None)):
        upright(g)
        swaps = diag_int(g, "mpc_node", "swaps")
        timeouts = diag_int(g, "sim_node", "timeouts")
        t_set = g.sim_time()
        if transport:
            assert g.set_param("mpc_node", "fpga_transport", transport)[0]
        assert g.set_param("mpc_node", "inference_backend", backend) == (True, "")
        g.wait_for(lambda: g.diag("mpc_node").get("backend") == backend and
                   diag_int(g, "mpc_node", "swaps") > swaps, 60, f"the swap to {backend}")
        assert theta_max(g, t_set) < 0.05                       # no upset while loading and swapping
        t_reset = run_from(g, X0)
        assert settled(g, t_reset)["success"]
        assert diag_int(g, "sim_node", "timeouts") == timeouts   # no control period dropped
        assert g.diag("mpc_node")["solver"] == "ilqr_tf"

    # A checkpoint that cannot load: exact iLQR keeps control and the diagnostics say why.
    upright(g)
    assert g.set_param("mpc_node", "model_path", "/nonexistent/model")[0]
    g.wait_for(lambda: "unavailable" in g.diag("mpc_node").get("backend_error", ""), 60, "the failed load")
    assert g.diag("mpc_node")["solver"] == "ilqr" and g.diag("mpc_node")["backend"] == "none"
    t_fail = g.sim_time()
    g.wait_sim_time(t_fail + 1.0, 30)
    assert theta_max(g, t_fail) < 0.05
    assert g.set_param("mpc_node", "model_path", str(tiny_model))[0]
    g.wait_for(lambda: g.diag("mpc_node").get("backend") == "torch", 60, "the recovery")


def test_malformed_input_is_rejected_and_counted(tf_graph):
    from quattro_msgs_py import conversions as cv, qos, topics
    from quattro_ros import middleware

    g = tf_graph
    node = middleware.create_node("injector", namespace=g.namespace, argv=[], domain_id=g.domain_id)
    T = node.types
    pubs = {name: node.create_publisher(tk, name, qos.COMMAND) for name, tk in (
        (topics.STATE, topics.JOINT_STATE), (topics.COMMAND, topics.FLOAT64_MULTI_ARRAY),
        (topics.MPC_SOLUTION, topics.JOINT_STATE), (topics.REFERENCE, topics.FLOAT64_MULTI_ARRAY),
        (topics.RESET, topics.FLOAT64_MULTI_ARRAY))}

    def joint_state(names, pos, vel):
        m = T.JointState()
        m.name, m.position, m.velocity = names, pos, vel
        return m

    def solution(names, effort):
        m = T.JointState()
        m.name, m.effort = names, effort
        return m

    names = ["cart_slider", "pole_hinge"]
    bad = {
        topics.STATE: [joint_state(names, [0.0], [0.0, 0.0]), joint_state(names, [np.nan, 0.0], [0.0, 0.0]),
                       joint_state(names, [0.0, 0.0], [np.inf, 0.0]), joint_state([], [], []),
                       joint_state(["a", "b"], [0.0, 0.0], [0.0, 0.0]), joint_state(names, [], [])],
        topics.COMMAND: [cv.array_to_multiarray(T, v, "force") for v in ([], [1.0, 2.0], [np.nan], [-np.inf])],
        topics.MPC_SOLUTION: [solution(["slider"], [0.0]), solution(["cart_force"], [np.nan]),
                              solution(["cart_force"], [np.inf]), solution(["cart_force"], []),
                              solution(["cart_force", "cart_force"], [0.0, 0.0])],
        topics.REFERENCE: [cv.array_to_multiarray(T, v, "reference") for v in ([0.0], [np.nan, 0.0, 0.0, 0.0],
                                                                             [0.0, 0.0, np.inf, 0.0])],
        topics.RESET: [cv.array_to_multiarray(T, v, "state") for v in ([0.0, 0.0, 0.0], [np.nan, 0.0, 0.0, 0.0],
                                                                     [0.0, -np.inf, 0.0, 0.0, 0.0])],
    }
    deadline = time.monotonic() + 30
    readers = {topics.STATE: 3, topics.COMMAND: 2, topics.MPC_SOLUTION: 1,      # nodes + the monitor
               topics.REFERENCE: 2, topics.RESET: 2}
    while not all(p.get_subscription_count() >= readers[t] for t, p in pubs.items()):
        assert time.monotonic() < deadline, "injector never matched the graph"
        time.sleep(0.05)
    upright(g)
    before = {n: {k: v for k, v in g.diag(n).items() if k.startswith("rejected")} for n in
              ("sim_node", "mpc_node", "blender_node")}
    steps_before, t_start = diag_int(g, "sim_node", "steps"), g.sim_time()
    # reference and reset keep one sample (QoS depth 1, as user commands): sent 50 ms apart so that none is
    # overwritten unread; the streaming topics are flooded, one message per topic every 4 ms.
    slow = {topics.REFERENCE, topics.RESET}
    rounds, longest = 40, max(len(m) for t, m in bad.items() if t not in slow)
    for i in range(rounds * longest):
        for topic, msgs in bad.items():
            if topic not in slow and i % longest < len(msgs):
                pubs[topic].publish(msgs[i % longest])
        time.sleep(0.004)
    slow_rounds = 5
    for _ in range(slow_rounds):
        for topic in slow:
            for msg in bad[topic]:
                pubs[topic].publish(msg)
                time.sleep(0.05)

    def count(node, topic):
        return int(g.diag(node).get(f"rejected[{topic}]", 0)) - int(before[node].get(f"rejected[{topic}]", 0))

    sent = {t: (slow_rounds if t in slow else rounds) * len(m) for t, m in bad.items()}
    want = {("sim_node", "command"): sent[topics.COMMAND], ("mpc_node", "state"): sent[topics.STATE],
            ("blender_node", "state"): sent[topics.STATE], ("blender_node", "mpc/solution"): sent[topics.MPC_SOLUTION],
            ("mpc_node", "reference"): sent[topics.REFERENCE], ("blender_node", "reference"): sent[topics.REFERENCE],
            ("sim_node", "reset"): sent[topics.RESET], ("mpc_node", "reset"): sent[topics.RESET]}
    try:
        try:
            g.wait_for(lambda: all(count(n, tp) == c for (n, tp), c in want.items()), 20, "every rejection counted")
        except RuntimeError:
            raise AssertionError({k: (count(*k), c) for k, c in want.items()})
    finally:
        node.destroy()
    assert not g.poll(), "a node exited"
    assert diag_int(g, "sim_node", "steps") > steps_before            # control continued
    g.wait_sim_time(g.sim_time() + 1.0, 30)
    assert theta_max(g, t_start) < 0.05


def test_wire_format_read_by_independent_subscriber(tf_graph):
    """A plain cyclonedds reader with its own IDL structs (ROS 2 type names and layouts) decodes
    ``state`` (sensor_msgs/JointState) and ``command`` (std_msgs/Float64MultiArray)."""
    script = os.path.join(os.path.dirname(__file__), "wire_idl.py")
    proc = subprocess.run([sys.executable, script, str(tf_graph.domain_id), tf_graph.namespace, "10", "30"],
                          capture_output=True, text=True, timeout=60,
                          env={k: v for k, v in os.environ.items() if k != "CYCLONEDDS_URI"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = json.loads(proc.stdout)
    states, commands = got["states"], got["commands"]
    assert len(states) >= 10 and len(commands) >= 10
    for s in states:
        assert s["name"] == ["cart_slider", "pole_hinge"] and s["effort"] == []
        assert len(s["position"]) == 2 and len(s["velocity"]) == 2 and all(np.isfinite(s["position"]))
        assert s["stamp"][0] >= 0 and 0 <= s["stamp"][1] < 1_000_000_000
    stamps = [a + b * 1e-9 for a, b in (s["stamp"] for s in states)]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))          # one state per control period, in order
    for c in commands:
        assert c["dim"] == [["force", 1, 1]] and c["data_offset"] == 0
        assert len(c["data"]) == 1 and np.isfinite(c["data"][0])


def test_killed_mpc_falls_back_to_lqr_then_blends_again(tf_graph):
    g = tf_graph
    upright(g)
    stale = 0.02                                             # blender stale_timeout: 2 control periods
    # Blending, by a report newer than its last transition: on a loaded machine a late answer can hand a
    # period to LQR before the kill, and that transition is not the one this test is about.
    def last_transition():
        t = g.diag("blender_node").get("last_transition_t", "none")
        return -np.inf if t == "none" else float(t)

    # The mode, the transition and the counts from one report: read apart, a transition to LQR arriving between
    # the reads (a late answer on a loaded machine) was counted in the baseline, and no later one came.
    seen = {}

    def blending():
        d, t = dict(g.diag("blender_node")), g.sim_time()
        lt = -np.inf if d.get("last_transition_t", "none") == "none" else float(d["last_transition_t"])
        if d.get("mode") == "blend" and lt < t - 0.5:
            seen.update(to_lqr=int(d["to_lqr"]), to_blend=int(d["to_blend"]), t=t)
            return True
        return False

    g.wait_for(blending, 60, "blending")
    to_lqr, to_blend, t_seen = seen["to_lqr"], seen["to_blend"], seen["t"]
    g.kill_node("mpc_node", signal.SIGKILL)
    # The switch comes after the report that showed blending; on a loaded machine it may come from a late
    # answer just before the kill: either way LQR alone must take over and hold.
    g.wait_for(lambda: diag_int(g, "blender_node", "to_lqr") > to_lqr and g.diag("blender_node")["mode"] == "lqr"
               and last_transition() > t_seen, 60, "the fallback to LQR")
    d = g.diag("blender_node")
    # In state time: LQR alone from the first state more than stale_timeout newer than the last solved one
    # (the MPC may still have solved states this process had not seen when it read t_seen).
    t_switch, t_solved = float(d["last_transition_t"]), float(d["mpc_solution_t"])
    assert t_seen < t_switch and t_seen - 0.5 < t_solved
    assert stale < t_switch - t_solved <= stale + 0.011      # one control period (10 ms) + the diagnostics' rounding
    g.wait_sim_time(g.sim_time() + 2.0, 60)
    # Up to stale_timeout the blender still mixes in the last (held) MPC command; the pole stays up.
    assert theta_max(g, t_seen) < 0.2

    g.start_node("mpc_node")
    g.wait_for(lambda: diag_int(g, "blender_node", "to_blend") > to_blend and
               g.diag("blender_node")["mode"] == "blend", START_S, "blending to resume")
    g.wait_sim_time(g.sim_time() + 1.0, 60)
    assert theta_max(g, t_seen) < 0.2
    assert int(g.diag("blender_node")["mpc_solutions"]) > 0
    assert g.exit_codes["mpc_node"] == [-signal.SIGKILL]      # the kill is visible, not hidden
