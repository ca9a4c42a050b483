"""A robot from its MJCF (or URDF) and a task file: what the loader reads from the model, the chart
state, MuJoCo's derivatives in it, closed loops through the generic path, and every bad input as a
clear error naming the file and the key."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest
from task_fixtures import ARM, FLOATER, PENDULUM, URDF, write_task

from quattro_ros.assembly.factory import make_model, make_policy, resolve_system
from quattro_ros.systems import InputError
from sim_bridge.closed_loop import run_closed_loop
from sim_bridge.physics import Physics
from sim_bridge.task import TaskError, load_task

PENDULUM_TASK = {"goal": {"keyframe": "up"}, "start": {"keyframe": "tilted"}, "horizon": 30,
                 "control_period": 0.02, "weights": {"qpos": {"swing": 10.0}, "qvel": 0.1, "ctrl": 0.01},
                 "success": {"state_error": 0.02, "hold_s": 0.5}, "duration": 3.0}


def test_the_mjcf_is_the_source_of_every_fact(tmp_path):
    s = load_task(write_task(tmp_path, PENDULUM, PENDULUM_TASK))
    model = mujoco.MjModel.from_xml_string(PENDULUM)
    assert (s.n, s.m, s.dt) == (2 * model.nv, model.nu, model.opt.timestep)
    assert s.integrator == "rk4" and s.control_period == pytest.approx(0.02)
    np.testing.assert_array_equal(s.u_min, [-8.0])
    np.testing.assert_array_equal(s.u_max, [8.0])
    assert s.state_names == ("swing", "swing_dot") and s.input_names == ("torque",)
    assert s.default_horizon == 30 and s.name == "task"
    np.testing.assert_allclose(s.start, [0.2, 0.0])           # keyframe "tilted", in the chart around "up"
    np.testing.assert_array_equal(s.x_goal, [0.0, 0.0])
    np.testing.assert_allclose(np.diag(s.cost.Q), [10.0, 0.1])


def test_the_goal_control_holds_the_goal_still(tmp_path):
    # Horizontal: the motor must carry the link's weight, m g l/2 = 1 * 9.81 * 0.25.
    s = load_task(write_task(tmp_path, PENDULUM, {**PENDULUM_TASK, "goal": {"qpos": [np.pi / 2]}}))
    assert abs(s.u_goal[0]) == pytest.approx(9.81 * 0.25, rel=1e-3)
    sim = Physics(s)
    sim.reset(s.x_goal)
    sim.apply(s.u_goal)
    sim.step(50)
    assert np.linalg.norm(sim.state() - s.x_goal) < 1e-6


def test_the_plan_integrator_is_the_mpcs_alone(tmp_path):
    """plan_integrator changes the MPC's copy of the model (and the task's fingerprint), not the plant."""
    plain = load_task(write_task(tmp_path / "a", PENDULUM, PENDULUM_TASK))
    fast = load_task(write_task(tmp_path / "b", PENDULUM, {**PENDULUM_TASK, "plan_integrator": "implicitfast"}))
    assert plain.integrator == "rk4" and fast.integrator == "implicitfast"
    assert make_model(plain).model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert make_model(fast).model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert Physics(fast).model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert fast.fingerprint != plain.fingerprint


def test_the_holding_control_probes_past_a_narrow_ctrlrange():
    """A ctrlrange that excludes 1 (the probe's unit control) must not clamp the probe."""
    from sim_bridge.task import holding_control
    xml = """<mujoco><option gravity="0 0 -9.81"/><worldbody><body><joint name="j" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02" mass="1"/></body></worldbody>
      <actuator><motor joint="j" gear="20" ctrlrange="-0.4 0.4"/></actuator></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    u = holding_control(model, np.array([0.3]), np.zeros(1))
    data = mujoco.MjData(model)
    data.qpos[:], data.ctrl[:] = [0.3], u
    mujoco.mj_forward(model, data)
    assert 0.05 < abs(u[0]) < 0.4 and abs(data.qacc[0]) < 1e-8
    assert not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL     # the model is left as it was


def test_a_free_base_round_trips_through_the_chart(tmp_path):
    s = load_task(write_task(tmp_path, FLOATER, {"goal": {"qpos": [0, 0, 1, 1, 0, 0, 0, 0]}}))
    assert (s.n, s.m) == (2 * 7, 3)
    rng = np.random.default_rng(0)
    smap = s.state_map()
    for _ in range(5):
        x = rng.normal(scale=0.5, size=s.n)
        qpos, qvel = s.state_to_mj(x)
        assert abs(np.linalg.norm(qpos[3:7]) - 1.0) < 1e-12
        np.testing.assert_allclose(s.state_from_mj(qpos, qvel), x, atol=1e-12)
        X = np.stack([x, 0.5 * x])
        q_b, v_b = smap.to_mj_batch(X)
        np.testing.assert_allclose(q_b[0], qpos, atol=1e-12)
        np.testing.assert_allclose(smap.from_mj_batch(q_b, v_b), X, atol=1e-12)


def test_mujoco_jacobians_are_those_of_the_chart_step(tmp_path):
    """A, B from MuJoCo's tangent-space differences and the chain rule equal plain finite differences
    of one step in the chart's own coordinates, rotations included."""
    s = load_task(write_task(tmp_path, FLOATER, {"goal": {"qpos": [0, 0, 1, 1, 0, 0, 0, 0]}}))
    model = make_model(s, "mujoco")
    rng = np.random.default_rng(1)
    x = rng.normal(scale=0.4, size=s.n)
    u = rng.uniform(-0.5, 0.5, size=s.m)
    A, B = model.linearize(x[None], u[None])
    h = 1e-6
    A_num = np.stack([(model.step(x + h * e, u) - model.step(x - h * e, u)) / (2 * h) for e in np.eye(s.n)], 1)
    B_num = np.stack([(model.step(x, u + h * e) - model.step(x, u - h * e)) / (2 * h) for e in np.eye(s.m)], 1)
    np.testing.assert_allclose(A[0], A_num, atol=2e-6)
    np.testing.assert_allclose(B[0], B_num, atol=2e-6)


def test_the_pendulum_is_balanced_upright_through_the_generic_path(tmp_path):
    s = load_task(write_task(tmp_path, PENDULUM, PENDULUM_TASK))
    policy, mpc, notes = make_policy(s, "ilqr")
    run = run_closed_loop(s, policy, s.start, 3.0, reference=mpc.reference)
    m = run.evaluate(s)
    assert m["success"], m
    assert m["final_state_error"] < 0.02
    assert not notes
    lqr_policy, _, _ = make_policy(s, "lqr")               # the LQR from MuJoCo's linearization at the goal
    assert run_closed_loop(s, lqr_policy, s.start, 3.0).evaluate(s)["success"]


def test_a_residual_moves_the_hand_to_its_target_and_is_reported_by_name(tmp_path):
    target = [0.3, 0.45, 0.0]
    s = load_task(write_task(tmp_path, ARM, {
        "goal": {"qpos": [0.0, 0.0]}, "start": {"qpos": [0.3, 0.5]}, "horizon": 30,
        "weights": {"qpos": 0.001, "qvel": 0.01, "ctrl": 0.01},
        "residuals": [{"sensor": "hand_pos", "weight": 100.0, "target": target}],
        "success": {"residual": 0.01, "hold_s": 0.5}}))
    policy, mpc, _ = make_policy(s, "ilqr")
    run = run_closed_loop(s, policy, s.start, 2.0)
    m = run.evaluate(s)
    assert m["success"], m
    assert m["residual_norms"]["hand_pos"] < 0.01
    mpc.extra_cost.set_target("hand_pos", [0.6, 0.0, 0.0])   # moved at run time, as the reference topic does
    assert mpc.extra_cost.norms(run.x_final)["hand_pos"] > 0.3
    moved = run_closed_loop(s, policy, run.x_final, 2.0)
    assert mpc.extra_cost.norms(moved.x_final)["hand_pos"] < 0.01


def test_a_urdf_gets_the_motors_its_task_gives(tmp_path):
    path = write_task(tmp_path, URDF, {"actuators": {"j1": {"ctrlrange": [-5, 5], "gear": 2.0},
                                                     "j2": {"ctrlrange": [-3, 3]}}}, robot_name="arm.urdf")
    s = load_task(path)
    assert s.input_names == ("j1", "j2") and s.n == 4
    np.testing.assert_array_equal(s.u_max, [5.0, 3.0])
    assert s.compile().actuator_gear[0, 0] == 2.0


def test_a_path_resolves_to_a_task_and_a_name_to_a_builtin(tmp_path):
    path = write_task(tmp_path, PENDULUM, PENDULUM_TASK)
    assert resolve_system(str(path)).fingerprint == load_task(path).fingerprint
    assert resolve_system("cartpole").name == "cartpole"
    with pytest.raises(InputError, match="task file"):
        resolve_system("acrobot")


def _change(task, dotted, value):
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in task.items()}
    head, _, rest = dotted.partition(".")
    if rest:
        out[head] = {**out.get(head, {}), rest: value}
    else:
        out[head] = value
    return out


BAD_TASKS = [
    ("goal.keyframe", _change(PENDULUM_TASK, "goal", {"keyframe": "nope"}), "no keyframe 'nope'"),
    ("goal.qpos", _change(PENDULUM_TASK, "goal", {"qpos": [0.0, 1.0]}), "must be 1 numbers"),
    ("weights.qpos.elbow", _change(PENDULUM_TASK, "weights.qpos", {"elbow": 1.0}), "no such name"),
    ("weights.ctrl.motor", _change(PENDULUM_TASK, "weights.ctrl", {"motor": 1.0}), "no such name"),
    ("control_period", _change(PENDULUM_TASK, "control_period", 0.015), "not a multiple"),
    ("path_site", _change(PENDULUM_TASK, "path_site", "hand"), "no site or body 'hand'"),
    ("residuals[0].sensor", _change(PENDULUM_TASK, "residuals", [{"sensor": "nope"}]), "no sensor 'nope'"),
    ("residuals[0].target", _change(PENDULUM_TASK, "residuals", [{"sensor": "tip_pos", "target": [0, 1]}]),
     "dimension, 3"),
    ("horizon", _change(PENDULUM_TASK, "horizon", 0), "positive integer"),
    ("plan_integrator", _change(PENDULUM_TASK, "plan_integrator", "verlet"), "'verlet' is not one of"),
    ("colour", _change(PENDULUM_TASK, "colour", "red"), "unknown key"),
    ("sensors.x.framepos", _change(PENDULUM_TASK, "sensors", {"x": {"framepos": "elbow"}}), "no site or body"),
]


@pytest.mark.parametrize("key,task,words", BAD_TASKS, ids=[b[0] for b in BAD_TASKS])
def test_a_bad_task_names_the_file_and_the_key(tmp_path, key, task, words):
    path = write_task(tmp_path, PENDULUM, task)
    with pytest.raises(TaskError, match=words) as err:
        load_task(path)
    assert str(path) in str(err.value) and f": {key}:" in str(err.value)


def test_bad_models_are_clear_errors(tmp_path):
    with pytest.raises(TaskError, match="no such task file"):
        load_task(tmp_path / "missing.yaml")
    with pytest.raises(TaskError, match="mjcf: .*does not load"):
        load_task(write_task(tmp_path / "a", "<mujoco><worldbody><body><geom type='sphere'/>", {}))
    with pytest.raises(TaskError, match="mjcf: no such file"):
        load_task(_task_naming(tmp_path / "b", "elsewhere.xml"))
    unlimited = PENDULUM.replace(' ctrlrange="-8 8"', "")
    with pytest.raises(TaskError, match="mjcf: actuator.*torque.*no ctrlrange"):
        load_task(write_task(tmp_path / "c", unlimited, PENDULUM_TASK))
    with pytest.raises(TaskError, match="actuators: a URDF needs actuators"):
        load_task(write_task(tmp_path / "d", URDF, {}, robot_name="arm.urdf"))
    with pytest.raises(TaskError, match="package 'not_a_package_here'"):
        load_task(_task_naming(tmp_path / "e", "package://not_a_package_here/robot.xml"))


def _task_naming(folder, mjcf):
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "task.yaml"
    path.write_text(f"mjcf: {mjcf}\n")
    return path


def test_x0_of_a_task_is_qpos_then_qvel(tmp_path):
    from quattro_ros.tools.sim import parse_x0
    s = load_task(write_task(tmp_path, FLOATER, {"goal": {"qpos": [0, 0, 1, 1, 0, 0, 0, 0]}}))
    x = parse_x0(s, ",".join(["0.1", "0", "1", "1", "0", "0", "0", "0.2"] + ["0"] * 7))
    np.testing.assert_allclose(x[:7], [0.1, 0, 0, 0, 0, 0, 0.2], atol=1e-12)
    with pytest.raises(InputError, match="needs 15 values"):
        parse_x0(s, "0,0,0")


@pytest.mark.parametrize("objtype,objname", [("site", "aft"), ("body", "flap"), ("xbody", "flap")])
def test_end_effector_jacobians_agree_with_finite_differences(tmp_path, objtype, objname):
    """The framepos shortcut (MuJoCo's point Jacobian, through the chart's rotation) gives the same
    Gauss-Newton terms as differencing the sensor, on a free-floating body."""
    from sim_bridge.residuals import SensorResiduals
    xml = FLOATER.replace("</actuator>", f'</actuator><sensor><framepos name="p" objtype="{objtype}" '
                                         f'objname="{objname}"/></sensor>')
    s = load_task(write_task(tmp_path, xml, {"goal": {"qpos": [0, 0, 1, 1, 0, 0, 0, 0]},
                                             "residuals": [{"sensor": "p", "weight": 3.0, "target": [1, 0, 1]}]}))
    res = SensorResiduals(s)
    assert res._frames is not None
    X = np.random.default_rng(2).normal(scale=0.3, size=(4, s.n))
    g, H = res.expand(X)
    res._frames = None
    g_fd, H_fd = res.expand(X)
    np.testing.assert_allclose(g, g_fd, atol=2e-5)
    np.testing.assert_allclose(H, H_fd, atol=2e-5)
