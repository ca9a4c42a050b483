"""Exact iLQR in closed loop with the MuJoCo plant: the foundation's acceptance sets.

CI runs a seeded subsample of the cart-pole grid and of the quadrotor's
Latin-hypercube starts; ``quattro bench correctness`` runs the full sets.
"""
import numpy as np
import pytest

from quattro_ros.control.metrics import closed_loop_cost, evaluate_run
from quattro_ros.control.policies import MPCPolicy
from quattro_ros.tools.collect import cartpole_grid_starts, quadrotor_lhs_starts
from quattro_ros.systems import get_system
from quattro_ros.assembly.factory import make_mpc, make_policy
from sim_bridge.closed_loop import run_closed_loop


def warm_exact_mpc(name):
    system = get_system(name)
    mpc, _ = make_mpc(system, "ilqr")
    mpc.warmup()
    return system, mpc


@pytest.fixture(scope="module")
def cartpole_mpc():
    return warm_exact_mpc("cartpole")


@pytest.fixture(scope="module")
def quad_mpc():
    return warm_exact_mpc("quadrotor")


def test_grid_has_the_papers_441_starts():
    grid = cartpole_grid_starts()
    assert grid.shape == (441, 4)
    assert np.isclose(grid[:, 0].min(), -0.5) and np.isclose(grid[:, 2].max(), 0.5)
    assert np.all(grid[:, [1, 3]] == 0)


def test_cartpole_stabilizes_from_grid_starts(cartpole_mpc):
    system, mpc = cartpole_mpc
    grid = cartpole_grid_starts()
    corners = [0, 20, 420, 440]  # the hardest: |x| = |theta| = 0.5
    sample = sorted(set(corners) | set(np.random.default_rng(7).choice(len(grid), 8, replace=False).tolist()))
    for i in sample:
        mpc.reset()
        run = run_closed_loop(system, MPCPolicy(mpc), grid[i], 5.0)
        m = run.evaluate("cartpole")
        assert m["success"], f"start {grid[i]} did not settle within 5 s: {m}"
        assert abs(run.x_final[2]) < 0.01 and abs(run.x_final[0]) < 0.05


def test_quadrotor_hovers_from_latin_hypercube_starts(quad_mpc):
    system, mpc = quad_mpc
    starts = quadrotor_lhs_starts(100, seed=1)
    for x0 in starts[np.random.default_rng(3).choice(100, 4, replace=False)]:
        mpc.reset()
        run = run_closed_loop(system, MPCPolicy(mpc), x0, 6.0)
        m = run.evaluate("quadrotor")
        assert m["success"], f"start {x0} did not hover: {m}"
        assert m["steady_state_error"] < 0.005 and m["settle_time_s"] <= 5.0
        # Hover height reached exactly: no sag from a wrong mass.
        assert abs(run.x_final[2] - 0.5) < 1e-3


def test_quadrotor_ten_second_hover_is_500_warm_started_solves(quad_mpc):
    """The paper's 10 s hover scenario: one solve per 20 ms period, each warm-started from the last
    plan, so after the first few a solve takes one or two iterations. (Its compute time is a
    benchmark number: ``quattro bench mpc``, BENCHMARKS.md.)"""
    system, mpc = quad_mpc
    mpc.reset()
    run = run_closed_loop(system, MPCPolicy(mpc), quadrotor_lhs_starts(1, seed=5)[0], 10.0)
    assert len(run.infos) == 500 and np.allclose(np.diff(run.t), system.control_period)
    assert run.evaluate("quadrotor")["success"]
    assert all(i["converged"] for i in run.infos[10:])
    assert np.mean([i["iterations"] for i in run.infos[10:]]) < 2.0


YAW_SPIN_START = np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 4.0])  # yaw 3 rad, 4 rad/s


def test_quadrotor_spinning_across_yaw_pi_turns_the_short_way():
    """Yaw read canonically, as on the graph's wire: spinning at 4 rad/s past yaw = pi, the MPC sees
    yaw jump to -pi and stops at yaw 0 ahead (2 pi unwrapped) instead of turning back through pi."""
    policy, mpc, _ = make_policy("quadrotor", "ilqr")
    run = run_closed_loop(mpc.system, policy, YAW_SPIN_START, 4.0)
    yaw = np.append(run.X[:, 8], run.x_final[8])
    assert np.all(np.abs(yaw) <= np.pi)
    assert yaw.max() > 3.05 and yaw.min() < -3.05                   # it crossed +-pi
    assert np.unwrap(yaw)[-1] == pytest.approx(2 * np.pi, abs=0.01)
    assert run.evaluate("quadrotor")["final_state_error"] < 0.02


def test_figure_eight_tracking():
    policy, mpc, _ = make_policy("quadrotor", "ilqr", reference="figure8")
    system = mpc.system
    x0 = mpc.reference.sample(0.0, system.dt, 1)[0]
    run = run_closed_loop(system, policy, x0, 8.0, reference=mpc.reference)
    m = evaluate_run("quadrotor", run.t, run.X, run.Xref, tracking=True)  # a moving reference: no final sample
    assert m["success"] and m["tracking_rms_error"] < 0.05, m


def test_lqr_and_blend_controllers_also_stabilize_the_cartpole():
    system = get_system("cartpole")
    for controller in ("lqr", "blend"):
        policy, _, _ = make_policy("cartpole", controller, model_path="/nonexistent")
        run = run_closed_loop(system, policy, np.array([0.1, 0.0, 0.15, 0.0]), 5.0)
        assert abs(run.x_final[2]) < 0.01, controller
        cost = closed_loop_cost(run.X, run.U, run.Xref, system.u_goal, system.cost.Q, system.cost.R)
        assert np.isfinite(cost)
