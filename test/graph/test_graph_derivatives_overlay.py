"""``quattro launch SYSTEM -p derivatives:=mujoco`` adds ``config/SYSTEM_mujoco.yaml`` after the
system's params file (and before the user's -p, which still win); no processes are started."""
from quattro_ros.tools.launch import Graph


def params_files(argv):
    return [argv[i + 1] for i, a in enumerate(argv) if a == "--params-file"]


def test_mujoco_derivatives_bring_their_overlay():
    g = Graph("quadrotor", params=["derivatives:=mujoco"], domain_id=0)
    files = params_files(g.argv("mpc_node"))
    assert [f.rsplit("/", 1)[-1] for f in files] == ["quadrotor.yaml", "quadrotor_mujoco.yaml"]
    argv = g.argv("mpc_node")
    assert argv.index("derivatives:=mujoco") > argv.index(files[-1])       # the user's -p comes last


def test_no_overlay_for_analytic_derivatives_or_without_a_params_file():
    assert len(params_files(Graph("quadrotor", domain_id=0).argv("mpc_node"))) == 1
    assert len(params_files(Graph("quadrotor", params=["derivatives:=analytic"], domain_id=0).argv("mpc_node"))) == 1
    g = Graph("quadrotor", params=["derivatives:=mujoco"], domain_id=0, params_file=False)
    assert params_files(g.argv("mpc_node")) == []


def test_the_overlays_recycle_and_run_exact_ilqr_with_ilqr_tf_settings_ready():
    """The measured winners (BENCHMARKS.md): exact iLQR on both, recycling, and on the quadrotor with
    chord steps and forward differences; iLQR-TF's settings hold for -p solver:=ilqr_tf on either."""
    from quattro_ros.middleware.ros_args import load_params_file
    from quattro_ros.paths import data_dir
    overlays = {}
    for system in ("cartpole", "quadrotor"):
        values = {}
        for _pattern, params in load_params_file(str(data_dir("config") / f"{system}_mujoco.yaml")):
            values.update(params)
        overlays[system] = values
        assert values["derivatives"] == "mujoco" and values["recycle_every"] == 1, system
        assert values["solver"] == "ilqr", system
        assert values["tf_confirm"] is True and values["tf_refresh_every"] == 0, system
    quad = overlays["quadrotor"]
    assert quad["recycle_steps"] == 3 and quad["fd_scheme"] == "forward"
    assert quad["model_path"] == "models/quadrotor_small"


def test_the_cartpole_has_its_mujoco_overlay_too():
    files = params_files(Graph("cartpole", params=["derivatives:=mujoco"], domain_id=0).argv("mpc_node"))
    assert files[-1].endswith("cartpole_mujoco.yaml")


def test_every_overlay_setting_is_an_mpc_node_parameter_in_range():
    """A typo in an overlay would be dropped by the node without a word: each key must be declared."""
    from quattro_ros.middleware.ros_args import load_params_file
    from quattro_ros.nodes.mpc_node import PARAMETERS
    from quattro_ros.paths import data_dir
    declared = {p.name: p for p in PARAMETERS}
    for system in ("cartpole", "quadrotor"):
        values = {}
        for _pattern, params in load_params_file(str(data_dir("config") / f"{system}_mujoco.yaml")):
            values.update(params)
        assert values["derivatives"] == "mujoco" and values["recycle_every"] >= 1
        for name, value in values.items():
            assert name in declared, (system, name)
            assert type(value) is type(declared[name].default) or isinstance(declared[name].default, float), name
