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


def test_the_overlay_makes_ilqr_tf_the_mujoco_default():
    from quattro_ros.middleware.ros_args import load_params_file
    from quattro_ros.paths import data_dir
    values = {}
    for _pattern, params in load_params_file(str(data_dir("config") / "quadrotor_mujoco.yaml")):
        values.update(params)
    assert values["solver"] == "ilqr_tf" and values["derivatives"] == "mujoco"


def test_the_cartpole_has_its_mujoco_overlay_too():
    files = params_files(Graph("cartpole", params=["derivatives:=mujoco"], domain_id=0).argv("mpc_node"))
    assert files[-1].endswith("cartpole_mujoco.yaml")
