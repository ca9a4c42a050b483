"""The nodes' parameters on both middlewares: a refused set has no side effect, a good one reaches the node's
settings object; and a run without the graph reads the same table with the same checks.

The MPC and the blender run in this process on the DDS middleware and, where it loads, on rclpy (whose
on-set callbacks run newest first: there an MPC that applied in its on-set callback started a predictor
load for ``solver:=ILQR`` before the choices check refused it).
"""
import pytest

from quattro_ros.middleware import rclpy_status
from quattro_ros.middleware.params import ParameterError

HAVE_RCLPY, RCLPY_MISSING = rclpy_status()
MIDDLEWARES = ["dds", pytest.param("rclpy", marks=pytest.mark.skipif(not HAVE_RCLPY, reason=RCLPY_MISSING))]


@pytest.fixture(params=MIDDLEWARES)
def start(request, monkeypatch):
    """``start(NodeClass, **params)`` -> the node in this process on each middleware; destroyed after."""
    from quattro_ros.tools.launch import pick_free_domain
    if request.param == "dds":
        pytest.importorskip("cyclonedds")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(pick_free_domain()))
    monkeypatch.setenv("QUATTRO_MIDDLEWARE", request.param)
    nodes = []

    def make(cls, **params):
        node = cls(argv=["--ros-args"] + [a for k, v in params.items() for a in ("-p", f"{k}:={v}")])
        nodes.append(node)
        return node

    yield make
    for node in nodes:
        node.node.destroy()
    if request.param == "rclpy":
        from quattro_ros.middleware import rclpy_node
        rclpy_node.shutdown()          # the next test's -p overrides go to a fresh rclpy.init


def test_a_refused_solver_starts_no_predictor_load(start, monkeypatch):
    from quattro_ros.nodes.mpc_node import MpcNode
    node = start(MpcNode, solver="ilqr")
    requests = []
    monkeypatch.setattr(node.loader, "request", lambda config, what: requests.append(config))
    ok, reason = node.node.set_parameters({"solver": "ILQR"})
    assert not ok and "not one of" in reason, reason
    assert requests == [] and node.params.values.solver == "ilqr" and node.node.get_parameter("solver") == "ilqr"

    ok, reason = node.node.set_parameters({"max_iterations": 3, "inference_backend": "tpu"})
    assert not ok and requests == [] and node.mpc.settings.max_iterations == 10, reason

    assert node.node.set_parameters({"solver": "ilqr_tf", "max_iterations": 3}) == (True, "")
    assert [c["solver"] for c in requests] == ["ilqr_tf"]           # one load, for the set that succeeded
    assert node.params.values.solver == "ilqr_tf" and node.mpc.settings.max_iterations == 3


def test_a_refused_set_leaves_the_blender_as_it_was(start):
    from quattro_ros.nodes.blender_node import BlenderNode
    node = start(BlenderNode, stale_timeout=0.015, realtime_priority=0)
    before = (node.stale_timeout, node.eps, node.reference)
    for values in ({"stale_timeout": 0.01, "eps_low": 5.0, "eps_high": 1.0},     # eps_low >= eps_high
                   {"stale_timeout": 0.01, "reference": "figure8"},             # the quadrotor's
                   {"stale_timeout": 0.01, "reference": "circle"},              # no such choice
                   {"stale_timeout": 0.01, "mpc_wait": 100.0}):                 # out of range
        ok, reason = node.node.set_parameters(values)
        assert not ok, values
        assert (node.stale_timeout, node.eps, node.reference) == before, values
        assert node.params.values.stale_timeout == node.node.get_parameter("stale_timeout") == 0.015
    assert node.node.set_parameters({"stale_timeout": 0.01, "mpc_wait": 0.5, "eps_high": 2.0}) == (True, "")
    assert node.stale_timeout == pytest.approx(0.01) and node.eps[1] == 2.0 and node.params.values.mpc_wait == 0.5


def test_settings_are_frozen_typed_and_refuse_unknown_names():
    from quattro_ros.nodes.mpc_node import PARAMETERS
    s = PARAMETERS.settings({p.name: p.default for p in PARAMETERS})
    assert isinstance(s.tolerance, float) and isinstance(s.max_iterations, int)
    with pytest.raises(Exception):
        s.horizon = 3                                     # frozen
    assert s.replace(tolerance=1).tolerance == 1.0        # an int for a float parameter is a float
    with pytest.raises(ParameterError, match="integer"):
        s.replace(max_iterations=2.5)
    with pytest.raises(ParameterError):
        s.replace(nope=1)
    from quattro_ros.nodes.sim_node import PARAMETERS as SIM
    sim = SIM.settings({p.name: p.default for p in SIM})
    assert sim.wait_for_nodes == ("mpc_node", "blender_node") and sim.initial_state == ()


def test_a_run_without_the_graph_reads_the_nodes_table_and_checks(tmp_path):
    from quattro_ros.nodes.blender_node import PARAMETERS as BLENDER
    from quattro_ros.nodes.mpc_node import PARAMETERS as MPC
    from quattro_ros.nodes.parameters import settings_from_args
    from quattro_ros.paths import data_dir

    config = data_dir("config")
    s, system = settings_from_args(MPC, [config / "cartpole.yaml", config / "cartpole_mujoco.yaml"],
                                   ["max_iterations:=4"])
    assert system.name == "cartpole" and s.derivatives == "mujoco" and s.recycle_every == 1 and s.tf_confirm
    assert s.max_iterations == 4 and s.horizon == 30
    with pytest.raises(ParameterError, match="not one of"):
        settings_from_args(MPC, [], ["solver:=ILQR"])
    with pytest.raises(ParameterError, match="out of range"):
        settings_from_args(MPC, [], ["recycle_steps:=0"])
    with pytest.raises(ParameterError, match="no parameter 'recycle_evry'"):
        settings_from_args(MPC, [], ["recycle_evry:=1"])
    with pytest.raises(ValueError, match="dt=0.02"):
        settings_from_args(MPC, [], ["dt:=0.02"])
    with pytest.raises(ValueError, match="eps_low < eps_high"):
        settings_from_args(BLENDER, [], ["eps_low:=2.0", "eps_high:=1.0"])
    task = tmp_path / "p.yaml"
    task.write_text("/**/mpc_node:\n  ros__parameters:\n    tolerance: 1\n")
    assert settings_from_args(MPC, [task])[0].tolerance == 1.0
