"""The n-link chain generator (``sim_bridge.chain_mjcf``): the models compile with the sizes and motors
the module states, the goal is held inside the motors' range, exact iLQR swings a small chain to its
goal, and the shipped chains (``robots/chain_<n>.xml``, ``.yaml``) are the files the generator writes."""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from quattro_ros.assembly.factory import make_policy
from sim_bridge.chain_mjcf import ARC, GRAVITY, LINK_LENGTH, LINK_MASS, chain_mjcf, chain_task, write_chain
from sim_bridge.closed_loop import run_closed_loop
from sim_bridge.task import load_task

ROBOTS = Path(__file__).resolve().parents[2] / "robots"
SHIPPED = (2, 4, 8, 12, 16)


@pytest.mark.parametrize("n", [1, 3, 12])
def test_the_chain_compiles_with_a_motor_on_every_hinge(tmp_path, n):
    s = load_task(write_chain(n, tmp_path))
    model = mujoco.MjModel.from_xml_string(chain_mjcf(n))
    assert (model.nq, model.nv, model.nu, model.njnt) == (n, n, n, n)
    assert (s.n, s.m) == (2 * n, n)
    assert np.all(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    np.testing.assert_array_equal(model.actuator_trnid[:, 0], np.arange(n))    # motor i drives hinge i
    np.testing.assert_array_equal(model.actuator_ctrlrange, np.tile([-1.0, 1.0], (n, 1)))
    # The base motor can hold the whole chain out horizontally, with the margin to spare.
    assert model.actuator_gear[0, 0] > LINK_MASS * GRAVITY * LINK_LENGTH * n ** 2 / 2
    np.testing.assert_allclose(s.x_goal, 0.0)                                   # the chart is about the goal
    np.testing.assert_allclose(s.start[:n], -ARC / n)                          # hanging straight down
    assert np.all(np.abs(s.u_goal) < 1.0)                                      # held inside the range


def test_the_goal_control_holds_the_arc_still(tmp_path):
    s = load_task(write_chain(4, tmp_path))
    model = s.compile()
    data = mujoco.MjData(model)
    data.qpos[:] = ARC / 4
    data.ctrl[:] = s.u_goal
    for _ in range(100):
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(data.qpos, ARC / 4, atol=1e-6)
    np.testing.assert_allclose(data.qvel, 0.0, atol=1e-5)


def test_exact_ilqr_swings_a_small_chain_to_its_goal(tmp_path):
    s = load_task(write_chain(2, tmp_path))
    policy, mpc, _ = make_policy(s, "ilqr", derivatives="mujoco", **s.mpc_params)
    m = run_closed_loop(s, policy, s.start, s.scenario_s, reference=mpc.reference).evaluate(s)
    assert m["success"], m
    assert m["final_state_error"] < 0.01


@pytest.mark.parametrize("n", SHIPPED)
def test_the_shipped_chain_is_what_the_generator_writes(n):
    assert (ROBOTS / f"chain_{n}.xml").read_text() == chain_mjcf(n)
    assert (ROBOTS / f"chain_{n}.yaml").read_text() == chain_task(n)

