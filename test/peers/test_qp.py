"""The linearized QP: OSQP's own matrices, CVXPY's DPP form, and the SQP loop around them."""
import numpy as np
import pytest

from peer_cases import STARTS, tiny

pytest.importorskip("osqp", reason="the peers extra is not installed (pip install -e '.[peers]')")

from quattro_ros.peers.qp import CvxpyQP, OSQPDirect, SQPController, linearization  # noqa: E402


def kkt_inputs(ocp, x0, A, B, c, Xref):
    """The QP's inputs from its KKT system (no input bound active): the independent answer."""
    s, T = ocp.system, ocp.horizon
    n, m = s.n, s.m
    nz, nx = (T + 1) * n + T * m, (T + 1) * n
    H = np.zeros((nz, nz))
    g = np.zeros(nz)
    for t in range(T + 1):
        W = ocp.cost.Qf if t == T else ocp.cost.Q
        H[t * n:(t + 1) * n, t * n:(t + 1) * n] = W
        g[t * n:(t + 1) * n] = -W @ Xref[t]
    for t in range(T):
        sl = slice(nx + t * m, nx + (t + 1) * m)
        H[sl, sl] = ocp.cost.R
        g[sl] = -ocp.cost.R @ s.u_goal
    E = np.zeros((nx, nz))
    e = np.zeros(nx)
    E[:n, :n] = np.eye(n)
    e[:n] = x0
    for t in range(T):
        r = slice((t + 1) * n, (t + 2) * n)
        E[r, (t + 1) * n:(t + 2) * n] = np.eye(n)
        E[r, t * n:(t + 1) * n] = -A[t]
        E[r, nx + t * m:nx + (t + 1) * m] = -B[t]
        e[r] = c[t]
    K = np.block([[H, E.T], [E, np.zeros((nx, nx))]])
    z = np.linalg.solve(K, np.concatenate([-g, e]))[:nz]
    return z[nx:].reshape(T, m)


def test_osqp_matrices_are_the_linearized_problem(system_name):
    mpc, ocp = tiny(system_name)
    x0 = ocp.system.x_goal + 0.2 * (STARTS[system_name] - ocp.system.x_goal)  # near: no input bound active
    U = ocp.Uref + 0.01
    X = ocp.model.rollout(x0, U)
    A, B, c = linearization(ocp, X, U)
    np.testing.assert_allclose(np.einsum("tij,tj->ti", A, X[:-1]) + np.einsum("tij,tj->ti", B, U) + c, X[1:],
                               atol=1e-12)
    expect = kkt_inputs(ocp, x0, A, B, c, ocp.Xref(0.0))
    assert np.all(expect > ocp.system.u_min) and np.all(expect < ocp.system.u_max), "a bound is active"
    Uqp, iters, ok = OSQPDirect(ocp, eps=1e-9).solve(x0, A, B, c, ocp.Xref(0.0), ocp.Uref)
    assert ok and iters > 0
    np.testing.assert_allclose(Uqp, expect, atol=1e-5)


def test_cvxpy_dpp_problem_equals_osqp():
    pytest.importorskip("cvxpy", reason="cvxpy is not installed")
    mpc, ocp = tiny("cartpole")
    x0 = 0.2 * STARTS["cartpole"]
    U = ocp.Uref.copy()
    X = ocp.model.rollout(x0, U)
    A, B, c = linearization(ocp, X, U)
    qp = CvxpyQP(ocp, "CLARABEL")
    assert qp.problem.is_dpp()
    Ucv, _, ok = qp.solve(x0, A, B, c, ocp.Xref(0.0), ocp.Uref)
    assert ok
    np.testing.assert_allclose(Ucv, kkt_inputs(ocp, x0, A, B, c, ocp.Xref(0.0)), atol=1e-5)


def test_sqp_reaches_ilqrs_optimum(system_name):
    mpc, ocp = tiny(system_name)
    x0 = STARTS[system_name]
    ref = mpc.solve(x0, 0.0)
    sqp = SQPController(ocp, OSQPDirect(ocp, eps=1e-9), mpc.settings, max_qp=50)
    r = sqp.solve(x0, 0.0)
    assert r.converged
    assert abs(ocp.cost_of(x0, r.U, ocp.Xref(0.0)) - ref.cost) <= 1e-6 * ref.cost


def test_warm_start_shifts_the_previous_solution():
    mpc, ocp = tiny("cartpole")
    sqp = SQPController(ocp, OSQPDirect(ocp), mpc.settings)
    x0 = STARTS["cartpole"]
    first = sqp.solve(x0, 0.0)
    again = sqp.solve(ocp.model.step(x0, first.u), ocp.dt)
    assert again.iterations < first.iterations


def test_ilqr_reaches_the_sqp_optimum_with_rotors_on_their_limits():
    """Issue 12: the first quadrotor start of the bench's cost match, full horizon, where rotors sit on
    both limits at the optimum; exact iLQR stopped 1.98 % above every peer there."""
    from quattro_ros.bench.peers import starts
    mpc, ocp = tiny("quadrotor", horizon=50)
    x0 = starts("quadrotor", 1)[0]
    ref = mpc.solve(x0, 0.0)
    assert np.any(ref.U <= ocp.system.u_min + 1e-9) and np.any(ref.U >= ocp.system.u_max - 1e-9)
    r = SQPController(ocp, OSQPDirect(ocp, eps=1e-9), mpc.settings, max_qp=50).solve(x0, 0.0)
    assert r.converged
    assert abs(ocp.cost_of(x0, r.U, ocp.Xref(0.0)) - ref.cost) <= 1e-6 * ref.cost
