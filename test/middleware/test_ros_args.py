"""The ROS 2 command line and params files, parsed without rcl."""
import pytest

from quattro_ros.middleware.ros_args import (
    RosArgsError, load_params_file, node_pattern_matches, parameter_overrides, parse_ros_args, parse_value,
    resolve_name, topic_remaps)


@pytest.mark.parametrize("text, expected", [
    ("1", 1), ("-3", -3), ("1.0", 1.0), ("1e-3", 1e-3), ("2.5E+2", 250.0), ("true", True), ("false", False),
    ("[1.0, 2.0]", [1.0, 2.0]), ("[1, 2]", [1, 2]), ("[1, 2.5]", [1.0, 2.5]), ("[a, b]", ["a", "b"]),
    ("ilqr_tf", "ilqr_tf"), ("/tmp/model.pt", "/tmp/model.pt"), ("", ""),
])
def test_parse_value_types_like_ros(text, expected):
    value = parse_value(text)
    assert value == expected and type(value) is type(expected)
    if isinstance(expected, list):
        assert [type(v) for v in value] == [type(v) for v in expected]


def test_mixed_list_is_rejected():
    with pytest.raises(RosArgsError, match="list must hold only"):
        parse_value("[1, true, a]")


def test_parse_full_command_line(tmp_path):
    argv = ["--foo", "--ros-args", "-p", "horizon:=30", "--param", "dt:=0.01", "-r", "__ns:=/cartpole",
            "-r", "__node:=mpc", "--params-file", str(tmp_path / "p.yaml"), "-r", "state:=sim/state",
            "--log-level", "debug", "--disable-rosout-logs", "--", "user_arg"]
    a = parse_ros_args(argv)
    assert a.user_args == ["--foo", "user_arg"]
    assert a.namespace == "/cartpole" and a.node_name == "mpc"
    assert a.params == [(None, "horizon", 30), (None, "dt", 0.01)]
    assert a.params_files == [str(tmp_path / "p.yaml")]
    assert a.remaps == [(None, "state", "sim/state")]
    assert a.log_level == "debug"


def test_node_specific_param_and_remap():
    a = parse_ros_args(["--ros-args", "-p", "mpc_node:horizon:=5", "-p", "dt:=0.02", "-r", "blender:cmd:=x"])
    assert parameter_overrides(a, "/cartpole/mpc_node") == {"horizon": 5, "dt": 0.02}
    assert parameter_overrides(a, "/cartpole/blender") == {"dt": 0.02}
    assert topic_remaps(a, "blender") == {"cmd": "x"} and topic_remaps(a, "mpc_node") == {}


@pytest.mark.parametrize("argv, message", [
    (["--ros-args", "-p"], "expects a value"),
    (["--ros-args", "-p", "horizon=30"], "NAME:=VALUE"),
    (["--ros-args", "--bogus"], "unknown ROS argument"),
    (["--ros-args", "-r", "__ns:=relative"], "absolute"),
])
def test_bad_arguments(argv, message):
    with pytest.raises(RosArgsError, match=message):
        parse_ros_args(argv)


def test_args_outside_ros_args_are_left_alone():
    a = parse_ros_args(["-p", "x:=1"])
    assert a.params == [] and a.user_args == ["-p", "x:=1"]


PARAMS_YAML = """
/**:
  ros__parameters:
    use_sim_time: true
    dt: 0.02
/cartpole/mpc_node:
  ros__parameters:
    horizon: 30
    dt: 0.01
    solver: ilqr_tf
    tolerance: 1e-6
    initial_state: [0.1, 0, 0.2, 0]
    limits:
      u_max: 10.0
cartpole:
  blender_node:
    ros__parameters:
      eps_low: 1.0
/**/sim_node:
  ros__parameters:
    sim_mode: lockstep
"""


def test_params_file_matching_and_precedence(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text(PARAMS_YAML)
    a = parse_ros_args(["--ros-args", "--params-file", str(path), "-p", "horizon:=40"])
    mpc = parameter_overrides(a, "/cartpole/mpc_node")
    assert mpc == {"use_sim_time": True, "dt": 0.01, "horizon": 40, "solver": "ilqr_tf", "tolerance": 1e-6,
                   "initial_state": [0.1, 0.0, 0.2, 0.0], "limits.u_max": 10.0}
    assert isinstance(mpc["initial_state"][1], float)
    assert parameter_overrides(a, "/cartpole/blender_node") == {"use_sim_time": True, "dt": 0.02,
                                                                 "eps_low": 1.0, "horizon": 40}
    assert parameter_overrides(a, "/quadrotor/sim_node")["sim_mode"] == "lockstep"
    assert "sim_mode" not in parameter_overrides(a, "/quadrotor/mpc_node")


def test_params_file_errors(tmp_path):
    with pytest.raises(RosArgsError, match="cannot read"):
        load_params_file(str(tmp_path / "missing.yaml"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("node:\n  horizon: 3\n")
    with pytest.raises(RosArgsError, match="ros__parameters"):
        load_params_file(str(bad))
    bad.write_text("[1, 2]\n")
    with pytest.raises(RosArgsError, match="expected a mapping"):
        load_params_file(str(bad))


@pytest.mark.parametrize("pattern, fqn, expected", [
    ("/**", "/a/b", True), ("/**/b", "/a/b", True), ("/**/b", "/b", True), ("/a/*", "/a/b", True),
    ("/a/*", "/a/b/c", False), ("/a/b", "/a/b", True), ("/b", "/a/b", False), ("/*/b", "/b", False),
])
def test_node_patterns(pattern, fqn, expected):
    assert node_pattern_matches(pattern, fqn) is expected


@pytest.mark.parametrize("name, expected", [
    ("state", "/cartpole/state"), ("mpc/command", "/cartpole/mpc/command"), ("/clock", "/clock"),
    ("~/debug", "/cartpole/mpc_node/debug"), ("cmd", "/cartpole/remapped"),
])
def test_resolve_name(name, expected):
    assert resolve_name(name, "/cartpole", "mpc_node", {"cmd": "remapped"}) == expected


def test_resolve_name_root_namespace_and_invalid():
    assert resolve_name("state", "/", "n") == "/state"
    for bad in ("2state", "a//b", "a/", "a__b"):
        with pytest.raises(ValueError, match="invalid ROS name"):
            resolve_name(bad, "/", "n")
