"""The shipped systems through the generic path (task files), as a regression check.

``robots/cartpole_mjcf.yaml`` is the shipped cart-pole MJCF with the built-in system's weights:
its chart state ``[x, theta, xdot, thetadot]`` is the built-in state ``[x, xdot, theta, thetadot]``
permuted, and its MPC runs the same MJCF at the same step with the same cost, so the closed loop
must cost what the built-in system's with MuJoCo derivatives costs (``quattro bench generic``
checks both systems over longer runs and several starts). Tolerances: the round trip is a
permutation through qpos / qvel, so exact; the closed loop differs only by the order of floating
point operations in the two state maps (observed cost ratios 1 +- 1e-11), against a 1 % target.

``robots/quadrotor_mjcf.yaml`` plans at 10 ms (``plan_step``) over the MJCF's 1 ms plant like the
built-in quadrotor's ``dt``; its goal control is ``mj_inverse``'s holding control, the hover thrust.
"""
import numpy as np
import pytest

from quattro_ros.assembly.factory import make_policy
from quattro_ros.bench.generic import builtin_cost, load_pair, lockstep, task_path, to_builtin_states, to_task_state
from sim_bridge.closed_loop import run_closed_loop
from sim_bridge.state_maps import state_map
from sim_bridge.task import TaskError, load_task


def test_cartpole_chart_is_the_builtin_state_permuted():
    system, task = load_pair("cartpole")
    smap = state_map("cartpole")
    rng = np.random.default_rng(7)
    X = rng.uniform([-1, -2, -3, -5], [1, 2, 3, 5], size=(20, 4))
    for x in X:
        xc = to_task_state(system, task, x)
        np.testing.assert_array_equal(xc, x[[0, 2, 1, 3]])          # [x, theta, xdot, thetadot]
        qpos, qvel = task.state_to_mj(xc)
        np.testing.assert_array_equal(smap.from_mj(qpos, qvel, np.empty(4)), x)
    np.testing.assert_array_equal(to_builtin_states(system, task, X[:, [0, 2, 1, 3]], X[0]), X)


def test_cartpole_task_has_the_builtin_problem():
    system, task = load_pair("cartpole")
    perm = [0, 2, 1, 3]                                           # chart index of each built-in coordinate
    np.testing.assert_array_equal(task.cost.Q[np.ix_(perm, perm)], system.cost.Q)
    np.testing.assert_array_equal(task.cost.R, system.cost.R)
    assert (task.dt, task.control_period, task.default_horizon, task.default_prompt_len) == \
        (system.dt, system.control_period, system.default_horizon, system.default_prompt_len)
    assert task.blend_thresholds == system.blend_thresholds and task.integrator == system.integrator
    np.testing.assert_array_equal(task.u_goal, system.u_goal)
    np.testing.assert_array_equal(np.c_[task.u_min, task.u_max], np.c_[system.u_min, system.u_max])


def test_cartpole_task_closed_loop_costs_what_the_builtin_costs():
    system, task = load_pair("cartpole")
    pol_b, _, _ = make_policy(system, "ilqr", derivatives="mujoco")
    pol_t, _, _ = make_policy(task, "ilqr")
    rb = run_closed_loop(system, pol_b, system.start, 1.0)
    rt = run_closed_loop(task, pol_t, to_task_state(system, task, system.start), 1.0)
    Xt = to_builtin_states(system, task, rt.X, system.start)
    cb, ct = builtin_cost(system, rb.X, rb.U), builtin_cost(system, Xt, rt.U)
    assert abs(ct / cb - 1.0) < 0.01, (cb, ct)
    # The bench's lockstep runs are the runs each gives alone.
    lb, lt = lockstep([(system, pol_b, system.start), (task, pol_t, to_task_state(system, task, system.start))], 1.0)
    np.testing.assert_allclose(lb.X, rb.X, rtol=0, atol=1e-9)
    np.testing.assert_allclose(lt.X, rt.X, rtol=0, atol=1e-9)


def test_quadrotor_task_plans_at_the_builtin_step_with_the_hover_thrust():
    system, task = load_pair("quadrotor")
    assert (task.dt, task.control_period, task.default_horizon) == \
        (system.dt, system.control_period, system.default_horizon)
    assert task.compile().opt.timestep == 0.001                    # the plant keeps the MJCF's step
    np.testing.assert_allclose(task.u_goal, system.u_goal, rtol=1e-12)
    # [p, rotation vector, v world, w body] <- [p, v world, rpy, w body]: Q on the same coordinates.
    perm = [0, 1, 2, 6, 7, 8, 3, 4, 5, 9, 10, 11]
    np.testing.assert_array_equal(task.cost.Q, system.cost.Q[np.ix_(perm, perm)])
    x = system.start
    np.testing.assert_allclose(to_builtin_states(system, task, to_task_state(system, task, x)[None], x)[0], x,
                               rtol=0, atol=1e-12)


def test_plan_step_must_be_a_multiple_of_the_mjcf_time_step(tmp_path):
    src = task_path("quadrotor")
    text = src.read_text().replace("mjcf: ../sim_bridge", f"mjcf: {src.parent.parent / 'sim_bridge'}")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    assert load_task(bad).dt == 0.01                               # the copy loads as it is
    bad.write_text(text.replace("plan_step: 0.01", "plan_step: 0.0025"))
    with pytest.raises(TaskError, match="plan_step: 0.0025 s is not a multiple"):
        load_task(bad)
    bad.write_text(text.replace("control_period: 0.02", "control_period: 0.015"))
    with pytest.raises(TaskError, match="control_period: 0.015 s is not a multiple of the plan step"):
        load_task(bad)
