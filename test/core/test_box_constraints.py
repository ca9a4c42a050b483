"""Input limits in iLQR: the box QP of the backward pass, and the constrained optimum it leads to."""
import itertools

import numpy as np
import pytest

from quattro_ros.control import MPCController, Problem, SolverSettings, solve
from quattro_ros.control.backward import backward_pass, box_qp
from quattro_ros.systems import DynamicsModel, QuadraticCost, get_system, make_model


def brute_force_box_qp(H, g, lo, hi):
    """argmin 1/2 x'Hx + g'x on lo <= x <= hi by trying every face of the box (3^m of them)."""
    m = g.shape[0]
    best, best_x = np.inf, None
    for faces in itertools.product((0, 1, 2), repeat=m):  # 0: on lo, 1: free, 2: on hi
        x = np.where(np.array(faces) == 0, lo, hi).astype(float)
        f = np.array(faces) == 1
        if f.any():
            x[f] = np.linalg.solve(H[np.ix_(f, f)], -(g[f] + H[np.ix_(f, ~f)] @ x[~f]))
            if np.any(x[f] < lo[f] - 1e-12) or np.any(x[f] > hi[f] + 1e-12):
                continue
        value = 0.5 * x @ H @ x + g @ x
        if value < best:
            best, best_x = value, x
    return best_x


def run_box_qp(H, g, lo, hi):
    m = g.shape[0]
    x, free = np.empty(m), np.empty(m, dtype=np.bool_)
    L, Hm, d = np.empty((m, m)), np.empty((m, m)), np.empty((m, 1))
    ok = box_qp(H, g, lo, hi, x, free, L, Hm, d, np.empty(m), np.empty(m), np.empty(m))
    return ok, x, free


@pytest.mark.parametrize("m", [1, 2, 4])
def test_box_qp_finds_the_constrained_minimum(m):
    rng = np.random.default_rng(m)
    held_somewhere = 0
    for _ in range(300):
        F = rng.normal(size=(m, m))
        H = F @ F.T + 0.05 * np.eye(m)
        g = rng.normal(scale=3.0, size=m)
        lo = -rng.uniform(0.0, 1.0, size=m)  # the nominal input is feasible: 0 is in the box
        hi = rng.uniform(0.0, 1.0, size=m)
        lo[rng.random(m) < 0.2] = 0.0        # ... and sometimes on a bound already
        ok, x, free = run_box_qp(H, g, lo, hi)
        expect = brute_force_box_qp(H, g, lo, hi)
        assert ok
        np.testing.assert_allclose(x, expect, atol=1e-9)
        # Held inputs are on a bound with the gradient pointing out; free ones have zero gradient
        # or sit on a bound that the gradient does not push past.
        grad = H @ x + g
        on_lo, on_hi = x <= lo + 1e-9, x >= hi - 1e-9
        assert np.all(~free <= ((on_lo & (grad > 0)) | (on_hi & (grad < 0))))
        assert np.all(np.abs(grad[free & ~on_lo & ~on_hi]) <= 1e-8 * (1 + np.abs(g).max()))
        held_somewhere += (~free).any()
    assert held_somewhere > 50  # the cases exercised the bounds, not only the interior


def test_box_qp_refuses_a_hessian_that_is_not_positive_definite():
    ok, _, _ = run_box_qp(np.diag([1.0, -1.0]), np.array([1.0, 1.0]), np.full(2, -1.0), np.full(2, 1.0))
    assert not ok


# Regularization as good as none, so that an iLQR step is the exact Newton step (horizon: unused by solve).
EXACT = SolverSettings(horizon=2, prompt_len=1, max_iterations=3, tolerance=1e-12, tolerance_abs=1e-14,
                       mu_init=1e-12, mu_min=1e-12)


class LinearModel(DynamicsModel):
    """x' = A x + B u: one iLQR step on it is one Newton step on a box-constrained QP."""

    def __init__(self, A, B):
        self.A, self.B = A, B
        self.n, self.m = B.shape
        self.dt = 1.0

    def step(self, x, u):
        return self.A @ x + self.B @ u

    def linearize(self, X, U):
        N = X.shape[0]
        return np.repeat(self.A[None], N, axis=0), np.repeat(self.B[None], N, axis=0)


def one_step_problem(H_goal, g_at_start, u_start, u_min, u_max):
    """A T = 1 problem x1 = x0 + u whose cost is 1/2 u'(R + Qf)u + ... with R + Qf = H_goal and
    gradient ``g_at_start`` at u_start; returns (problem, x0, the QP's constrained minimizer)."""
    m = H_goal.shape[0]
    R = 0.01 * np.eye(m)
    Qf = H_goal - R
    model = LinearModel(np.eye(m), np.eye(m))
    x0 = np.zeros(m)
    # g = R (u - 0) + Qf (x0 + u - r1)  at u = u_start  ->  r1
    r1 = u_start - np.linalg.solve(Qf, g_at_start - R @ u_start)
    problem = Problem(model, QuadraticCost(np.zeros((m, m)), R, Qf), np.stack([x0, r1]), np.zeros((1, m)),
                      u_min, u_max)
    du = brute_force_box_qp(H_goal, g_at_start, u_min - u_start, u_max - u_start)
    return problem, x0, u_start + du


def test_a_coupled_input_leaves_its_bound_when_that_lowers_the_cost():
    """Both inputs on their upper bound, coupled. The unconstrained step pushes both further out,
    but only the first input's gradient points out: the optimum moves the second one inward.
    Holding inputs by the sign of the unconstrained step held both and never moved."""
    H = np.array([[1.01, -0.9], [-0.9, 1.01]])
    g = np.array([-1.0, 0.2])
    u_start, u_min, u_max = np.ones(2), -np.ones(2), np.ones(2)
    assert np.all(-np.linalg.solve(H, g) > 0)  # the unconstrained step: both outward
    problem, x0, u_opt = one_step_problem(H, g, u_start, u_min, u_max)
    assert u_opt[0] == 1.0 and u_opt[1] < 1.0 - 0.1
    X = problem.model.rollout(x0, u_start[None])
    A, B = problem.model.linearize(X[:-1], u_start[None])
    k, K = np.zeros((1, 2)), np.zeros((1, 2, 2))
    s, S = np.zeros(2), np.zeros((2, 2))
    c = problem.cost
    ok, dV1, dV2 = backward_pass(A, B, X, u_start[None], problem.Xref, problem.Uref, c.Q, c.R, c.Qf,
                                 u_min, u_max, 0.0, 0, k, K, s, S)
    assert ok and dV1 + dV2 < 0
    np.testing.assert_allclose(u_start + k[0], u_opt, atol=1e-12)
    np.testing.assert_array_equal(K[0, 0], 0.0)    # the held input gets no feedback
    res = solve(problem, x0, u_start[None], EXACT)
    np.testing.assert_allclose(res.U[0], u_opt, atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_one_step_of_ilqr_on_a_linear_problem_lands_on_the_box_qp_optimum(seed):
    rng = np.random.default_rng(seed)
    m = 4
    for _ in range(50):
        F = rng.normal(size=(m, m))
        H = F @ F.T + 0.1 * np.eye(m)
        u_min, u_max = np.zeros(m), np.full(m, 2.0)
        u_start = rng.choice([0.0, 1.0, 2.0], size=m)  # some inputs start on a bound
        problem, x0, u_opt = one_step_problem(H, rng.normal(scale=3.0, size=m), u_start, u_min, u_max)
        res = solve(problem, x0, u_start[None], EXACT)
        np.testing.assert_allclose(res.U[0], u_opt, atol=1e-9)


def open_loop_gradient(problem, X, U):
    """dJ/dU with the state rolled out (the adjoint recursion): independent of the backward pass."""
    c = problem.cost
    A, B = problem.model.linearize(X[:-1], U)
    lam = c.Qf @ (X[-1] - problem.Xref[-1])
    g = np.empty_like(U)
    for t in range(U.shape[0] - 1, -1, -1):
        g[t] = c.R @ (U[t] - problem.Uref[t]) + B[t].T @ lam
        lam = c.Q @ (X[t] - problem.Xref[t]) + A[t].T @ lam
    return g


def test_quadrotor_optimum_with_rotors_on_their_limits_meets_the_kkt_conditions():
    """The first cost-match start of ``quattro bench peers``: rotors sit on both limits at the optimum.
    Free inputs: zero gradient; inputs on u_min: gradient >= 0; on u_max: gradient <= 0."""
    from quattro_ros.tools.collect import quadrotor_lhs_starts
    system = get_system("quadrotor")
    mpc = MPCController(system, make_model(system), SolverSettings(horizon=50, max_iterations=200,
                                                                   tolerance=1e-10, tolerance_abs=1e-12))
    x0 = quadrotor_lhs_starts(100, seed=1)[0]
    r = mpc.solve(x0, 0.0)
    problem = Problem(mpc.model, mpc.cost, r.Xref, np.tile(system.u_goal, (50, 1)), system.u_min, system.u_max)
    g = open_loop_gradient(problem, r.X, r.U)
    on_lo, on_hi = r.U <= system.u_min + 1e-9, r.U >= system.u_max - 1e-9
    assert on_lo.any() and on_hi.any()
    free = ~(on_lo | on_hi)
    scale = np.abs(g).max()
    assert np.abs(g[free]).max() <= 1e-5 * scale
    assert g[on_lo].min() >= -1e-5 * scale
    assert g[on_hi].max() <= 1e-5 * scale
