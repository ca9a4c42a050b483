"""The benches take mpc_node's settings the node's way: ``--params-file`` and ``-p`` through its table, with
its checks and its messages, under each bench's own configurations; a variant's keys too."""
from types import SimpleNamespace

import pytest

from quattro_ros.bench import mpc_settings, mujoco_tf, suites
from quattro_ros.nodes.mpc_node import PARAMETERS
from quattro_ros.nodes.parameters import overrides_from_args, settings_from_args
from quattro_ros.systems import InputError


def node_message(*assignments) -> str:
    """What mpc_node itself says of ``-p`` ``assignments`` (cart-pole)."""
    with pytest.raises(ValueError) as exc:
        settings_from_args(PARAMETERS, (), assignments, given={"system": "cartpole"})
    return str(exc.value)


def bench(*argv) -> int:
    from quattro_ros.cli import main
    return main(["bench", *argv, "--no-markdown", "--out-dir", "/nonexistent/never-written"])


@pytest.mark.parametrize("assignment", ["no_such_parameter:=1", "max_iterations:=0", "fd_scheme:=sideways",
                                        "tolerance:=abc"])
@pytest.mark.parametrize("suite", suites.PARAMETER_SUITES)
def test_a_bad_p_is_refused_with_the_nodes_message_before_the_suite_runs(suite, assignment, capsys):
    assert bench(suite, "-p", assignment) == 2
    err = capsys.readouterr().err
    assert node_message(assignment) in err and err.startswith(f"quattro bench {suite}: ")


def test_a_p_of_what_the_suite_sets_itself_or_for_a_suite_without_mpc_settings_is_refused(capsys):
    assert bench("iteration", "-p", "derivatives:=fd") == 2
    assert "sets mpc_node's derivatives itself (--derivatives)" in capsys.readouterr().err
    assert bench("generic", "-p", "max_iterations:=3") == 2
    assert "this suite does not take them" in capsys.readouterr().err
    assert bench("iteration", "-p", "system:=quadrotor") == 2
    assert "not a -p" in capsys.readouterr().err
    assert bench("chain", "-p", "model_path:=models/cartpole") == 2
    assert "sets mpc_node's model_path itself (models/chain_<n>" in capsys.readouterr().err


@pytest.fixture
def params_file(tmp_path):
    path = tmp_path / "mpc.yaml"
    path.write_text("/**/mpc_node:\n  ros__parameters:\n    max_iterations: 3\n    tolerance: 0.01\n"
                    "    solver: ilqr_tf\n    rate_hz: 50.0\n")     # solver: the suite's; rate_hz: the graph's
    return path


def test_a_params_files_values_reach_the_iteration_suites_mpcs(params_file, monkeypatch):
    built = []

    def replay(mpcs, xs, ts):
        built.extend(mpcs)
        return [{"median_ms": 1.0, "p10_ms": 1.0, "p90_ms": 1.0, "mean_ms": 1.0, "iterations_mean": 1.0,
                 "phase_ms": dict.fromkeys(("linearize", "backward", "predict", "forward"), 0.25)} for _ in mpcs]

    monkeypatch.setattr(suites, "replay_side_by_side", replay)
    monkeypatch.setattr(suites, "tf_configs", lambda name, backends: [])
    args = SimpleNamespace(systems=["cartpole"], derivatives=["analytic"], backends=[], solves=3,
                           params_file=[str(params_file)], params=["tolerance:=0.002"])
    out = suites.bench_iteration(args)
    (mpc,) = built
    assert (mpc.settings.solver, mpc.settings.max_iterations, mpc.settings.tolerance) == ("ilqr", 3, 0.002)
    assert f"--params-file {params_file} -p tolerance:=0.002`" in out["markdown"]


def test_the_tracking_suites_mpcs_take_the_base_under_their_own(params_file):
    from quattro_ros.bench.tracking import OWNED, configurations

    args = SimpleNamespace(params_file=[str(params_file)], params=["recycle_every:=2"])
    ((label, _, _, exact),) = configurations([], mpc_settings.base_keywords("quadrotor", args, OWNED))
    assert (exact.settings.max_iterations, exact.settings.recycle_every, exact.settings.solver) == (3, 2, "ilqr")
    assert exact.reference.w > 0          # the figure-eight, the bench's own


def test_a_variant_key_mpc_node_does_not_have_is_refused_with_its_message():
    with pytest.raises(InputError) as exc:
        mujoco_tf.parse_variant("fast:recycle_every=1,recycle_evry=2")
    with pytest.raises(ValueError) as node:
        overrides_from_args(PARAMETERS, (), ["recycle_evry:=2"])
    assert str(exc.value) == f"variant fast: {node.value}"
    with pytest.raises(InputError, match="derivatives is the run's"):
        mujoco_tf.parse_variant("x:derivatives=fd")


def test_a_variants_values_are_checked_by_the_table_and_reach_the_settings():
    name, values = mujoco_tf.parse_variant("c:tf_refresh_every=0,tf_confirm=true,fd_scheme=forward")
    assert (name, values) == ("c", {"tf_refresh_every": 0, "tf_confirm": True, "fd_scheme": "forward"})
    configs = mujoco_tf.configurations([1], [5], None, {}, variants=[(name, values)],
                                       exact_variants=[mujoco_tf.parse_variant("r:recycle_every=1")])
    kw = mujoco_tf.keywords("cartpole", configs, "analytic", "hover", params=["max_iterations:=4"])
    assert set(kw) == {"ilqr t1", "ilqr t1 r", "ilqr_tf t1 c"}
    tf = kw["ilqr_tf t1 c"]
    assert (tf["solver"], tf["tf_refresh_every"], tf["tf_confirm"], tf["fd_scheme"]) == ("ilqr_tf", 0, True, "forward")
    assert kw["ilqr t1 r"]["recycle_every"] == 1 and kw["ilqr t1"]["recycle_every"] == 0
    assert all(k["max_iterations"] == 4 for k in kw.values())
    bad = mujoco_tf.configurations([1], [5], None, {}, solvers=("ilqr",),
                                   exact_variants=[mujoco_tf.parse_variant("r:recycle_steps=0")])
    with pytest.raises(InputError) as exc:
        mujoco_tf.keywords("cartpole", bad, "analytic", "hover")
    assert str(exc.value) == f"ilqr t1 r: {node_message('recycle_steps:=0')}"


def test_the_side_by_side_bench_refuses_a_bad_variant_before_it_runs(capsys):
    with pytest.raises(SystemExit):
        mujoco_tf.main(["--system", "cartpole", "--variant", "x:no_such=1"])
    assert "mpc_node has no parameter 'no_such'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        mujoco_tf.main(["--system", "cartpole", "-p", "threads:=2"])
    assert "sets mpc_node's threads itself (--threads)" in capsys.readouterr().err


def test_the_correctness_suites_mpc_takes_the_params_file(params_file, monkeypatch):
    import numpy as np

    from quattro_ros.tools import collect

    built, build = [], mpc_settings.build

    def recording(*a, **kw):
        built.append(build(*a, **kw)[0])
        return built[-1], []

    monkeypatch.setattr(mpc_settings, "build", recording)
    monkeypatch.setattr(collect, "cartpole_grid_starts", lambda: np.array([[0.1, 0.0, 0.1, 0.0]]))
    args = SimpleNamespace(systems=["cartpole"], seed=1, params_file=[str(params_file)], params=[])
    out = suites.bench_correctness(args)
    assert out["results"]["cartpole"]["starts"] == 1
    (mpc,) = built
    assert (mpc.settings.solver, mpc.settings.max_iterations, mpc.settings.tolerance) == ("ilqr", 3, 0.01)
