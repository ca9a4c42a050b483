"""The iLQR solver: exactness of its stages and its termination."""
import numpy as np
import pytest

from quattro_ros.control import MPCController, Problem, SolverSettings, partial_backward_pass, solve
from quattro_ros.control.backward import backward_pass
from quattro_ros.control.ilqr import Jacobians, PhaseTimer
from quattro_ros.control.lqr import lqr_gain
from quattro_ros.systems import InputError, get_system, make_model


def problem_for(system, T, x_start=None):
    model = make_model(system)
    Xref = np.tile(system.x_goal, (T + 1, 1))
    Uref = np.tile(system.u_goal, (T, 1))
    return Problem(model, system.cost, Xref, Uref, system.u_min, system.u_max)


def numpy_backward(A, B, X, U, prob):
    """Textbook Riccati recursion (paper eqs. 10, 13, 14) in plain numpy, unconstrained."""
    c = prob.cost
    T = U.shape[0]
    s = c.Qf @ (X[T] - prob.Xref[T])
    S = c.Qf.copy()
    k = np.zeros_like(U)
    K = np.zeros((T, U.shape[1], X.shape[1]))
    for t in range(T - 1, -1, -1):
        Qx = c.Q @ (X[t] - prob.Xref[t]) + A[t].T @ s
        Qu = c.R @ (U[t] - prob.Uref[t]) + B[t].T @ s
        Qxx = c.Q + A[t].T @ S @ A[t]
        Quu = c.R + B[t].T @ S @ B[t]
        Qux = B[t].T @ S @ A[t]
        k[t] = -np.linalg.solve(Quu, Qu)
        K[t] = -np.linalg.solve(Quu, Qux)
        s = Qx + K[t].T @ Quu @ k[t] + K[t].T @ Qu + Qux.T @ k[t]
        S = Qxx + K[t].T @ Quu @ K[t] + K[t].T @ Qux + Qux.T @ K[t]
    return k, K, s, S


@pytest.mark.parametrize("name", ["cartpole", "quadrotor"])
def test_backward_pass_matches_textbook_recursion(name):
    system = get_system(name)
    T = 20
    prob = problem_for(system, T)
    rng = np.random.default_rng(0)
    U = np.tile(system.u_goal, (T, 1)) + rng.normal(scale=0.05, size=(T, system.m))
    x0 = system.x_goal + rng.normal(scale=0.1, size=system.n)
    X = prob.model.rollout(x0, U)
    A, B = prob.model.linearize(X[:-1], U)
    k, K = np.zeros((T, system.m)), np.zeros((T, system.m, system.n))
    s, S = np.zeros(system.n), np.zeros((system.n, system.n))
    ok, dV1, dV2 = backward_pass(A, B, X, U, prob.Xref, prob.Uref, system.cost.Q, system.cost.R, system.cost.Qf,
                                 np.full(system.m, -1e9), np.full(system.m, 1e9), 0.0, 0, k, K, s, S)
    kr, Kr, sr, Sr = numpy_backward(A, B, X, U, prob)
    assert ok and dV1 < 0
    np.testing.assert_allclose(k, kr, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(K, Kr, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(S, Sr, rtol=1e-8, atol=1e-10 * np.abs(Sr).max())


def test_partial_backward_pass_equals_the_tail_of_the_full_pass():
    """What an iLQR-TF step runs: the last p steps linearized (the rest of A, B left as garbage),
    the partial pass there; its gains are the tail of the textbook full pass's."""
    system = get_system("quadrotor")
    T, p = 30, 4
    prob = problem_for(system, T)
    U = np.tile(system.u_goal, (T, 1)) + 0.1
    X = prob.model.rollout(system.x_goal + 0.05, U)
    jac = Jacobians(prob.model, T)
    jac.A[:], jac.B[:] = np.nan, np.nan
    jac.cover(X, U, p)
    assert np.isnan(jac.A[T - p - 1]).all() and not np.isnan(jac.A[T - p:]).any()
    k, K = np.full((T, 4), np.nan), np.full((T, 4, 12), np.nan)
    ok, expected = partial_backward_pass(prob, jac.A, jac.B, X, U, p, 0.0, k, K)
    kr, Kr, _, _ = numpy_backward(*prob.model.linearize(X[:-1], U), X, U, prob)
    assert ok and expected < 0
    np.testing.assert_allclose(k[T - p:], kr[T - p:], rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(K[T - p:], Kr[T - p:], rtol=1e-8, atol=1e-10)
    assert np.isnan(k[:T - p]).all()                                  # the predictor's part is untouched


def test_jacobians_fill_only_the_missing_steps():
    """After a failed prediction the exact pass linearizes only the steps the prompt did not."""
    system = get_system("cartpole")
    T, p = 30, 5
    prob = problem_for(system, T)
    U = np.full((T, 1), 0.5)
    X = prob.model.rollout(np.array([0.1, 0.0, 0.2, 0.0]), U)
    calls = []
    model = prob.model

    class Counting:
        n, m = model.n, model.m

        def linearize(self, Xs, Us):
            calls.append(Us.shape[0])
            return model.linearize(Xs, Us)

    jac = Jacobians(Counting(), T)
    jac.cover(X, U, p)
    jac.cover(X, U, p)
    jac.cover(X, U, T)
    assert calls == [p, T - p]
    A, B = model.linearize(X[:-1], U)
    np.testing.assert_array_equal(jac.A, A)
    np.testing.assert_array_equal(jac.B, B)
    jac.invalidate()
    jac.cover(X, U, T)
    assert calls == [p, T - p, T]


def test_solver_lowers_cost_monotonically_and_converges():
    system = get_system("cartpole")
    prob = problem_for(system, 30)
    res = solve(prob, np.array([0.2, 0.0, 0.3, 0.0]), np.zeros((30, 1)), SolverSettings(max_iterations=50))
    assert res.converged and res.reason == "converged"
    assert res.cost < 0.5 * res.initial_cost
    # One more iteration from the converged plan barely changes the cost.
    again = solve(prob, res.X[0], res.U, SolverSettings(max_iterations=1))
    assert abs(again.cost - res.cost) <= 1e-3 * res.cost
    assert set(res.timings_ms) == {"linearize", "backward", "predict", "forward"}


def test_a_time_budget_ends_the_solve_after_the_iteration_that_fits():
    system = get_system("cartpole")
    prob = problem_for(system, 30)
    x0, U0 = np.array([0.2, 0.0, 0.3, 0.0]), np.zeros((30, 1))
    free = solve(prob, x0, U0, SolverSettings(max_iterations=50))
    assert free.iterations > 2
    # A budget below one iteration's time: the first iteration runs, no second starts.
    tight = solve(prob, x0, U0, SolverSettings(max_iterations=50, time_budget_ms=1e-6))
    assert (tight.iterations, tight.reason, tight.converged) == (1, "time_budget_ms (the next iteration would end "
                                                                    "after it)", False)
    assert tight.cost < tight.initial_cost
    # A generous budget changes nothing.
    loose = solve(prob, x0, U0, SolverSettings(max_iterations=50, time_budget_ms=1e6))
    assert (loose.iterations, loose.cost, loose.reason) == (free.iterations, free.cost, free.reason)


def test_over_budget_extrapolates_the_pace_so_far():
    from quattro_ros.control.ilqr import over_budget
    assert not over_budget(0.0, 10.0, 1)                 # no budget
    assert over_budget(10.0, 0.006, 1)                   # 6 ms for one: a second would end at 12 ms
    assert not over_budget(10.0, 0.006, 2)               # 6 ms for two: a third would end at 9 ms


def test_control_limits_are_respected():
    system = get_system("quadrotor")
    prob = problem_for(system, 50)
    x0 = system.x_goal.copy()
    x0[2] = -1.0  # far below: the optimal plan saturates the rotors
    res = solve(prob, x0, np.tile(system.u_goal, (50, 1)), SolverSettings(horizon=50, prompt_len=1,
                                                                           max_iterations=30))
    assert res.U.max() <= 13.0 + 1e-12 and res.U.min() >= -1e-12
    assert np.isclose(res.U.max(), 13.0)


def test_unconstrained_ilqr_near_goal_agrees_with_lqr():
    system = get_system("cartpole")
    model = make_model(system)
    A, B = model.linearize(system.x_goal[None], system.u_goal[None])
    K_lqr = lqr_gain(A[0], B[0], system.cost.Q, system.cost.R)
    mpc = MPCController(system, model, SolverSettings(horizon=30, terminal_cost="lqr", max_iterations=20,
                                                      tolerance=1e-10))
    x = np.array([0.0, 0.0, 1e-4, 0.0])
    u = mpc.solve(x).u
    # LQR terminal cost + near-linear regime: the first MPC input is the LQR input.
    np.testing.assert_allclose(u, -K_lqr @ x, rtol=1e-3)


def test_mpc_warm_start_shifts_the_plan():
    system = get_system("cartpole")
    mpc = MPCController(system, make_model(system), SolverSettings())
    first = mpc.solve(np.array([0.1, 0, 0.2, 0]), 0.0)
    assert first.iterations >= 2
    x1 = make_model(system).step(first.X[0], first.U[0])
    second = mpc.solve(x1, system.dt)
    assert second.iterations < first.iterations


@pytest.mark.parametrize("kwargs,match", [({"horizon": 1}, "horizon must be an integer >= 2"),
                                          ({"horizon": 10, "prompt_len": 10}, "prompt_len must be"),
                                          ({"solver": "magic"}, "solver must be one of ilqr, ilqr_tf"),
                                          ({"max_iterations": 0}, "max_iterations must be"),
                                          ({"tolerance": -1.0}, "tolerance must be > 0"),
                                          ({"terminal_cost": "big"}, "terminal_cost must be one of"),
                                          ({"time_budget_ms": -1.0}, "time_budget_ms must be >= 0")])
def test_bad_settings_are_refused_with_the_reason(kwargs, match):
    with pytest.raises(InputError, match=match):
        SolverSettings(**kwargs)


def test_an_unfinished_plan_worse_than_the_lqr_plan_is_dropped_for_it():
    """After an unconverged solve the next starts from the cheaper of the shifted plan and the LQR plan, so
    one-iteration solves cannot drift from a bad plan (all rotors off) that the plant has left behind."""
    from quattro_ros.control import ilqr
    system = get_system("quadrotor")
    x = system.x_goal.copy()
    x[0] += 0.3
    results = {}
    for guard in (True, False):
        mpc = MPCController(system, make_model(system), SolverSettings(horizon=50, prompt_len=1, max_iterations=1))
        first = mpc.solve(x, 0.0)
        assert not first.converged and first.lqr_start      # a cold start: the LQR plan beats hover thrust here
        mpc._U = np.zeros_like(mpc._U)                        # an unfinished plan gone bad: rotors off
        if not guard:
            mpc._finished = True                              # pretend it finished: the old behaviour
        report = mpc.solve(x, system.dt)
        Xref = mpc.reference.sample(system.dt, system.dt, 51)
        prob = Problem(mpc.model, mpc.cost, Xref, np.tile(system.u_goal, (50, 1)), system.u_min, system.u_max)
        X_lqr, U_lqr = mpc.lqr_plan(x, Xref)
        np.testing.assert_allclose(X_lqr, mpc.model.rollout(x, U_lqr), rtol=1e-12, atol=1e-12)
        results[guard] = (report, ilqr.evaluate(prob, X_lqr, U_lqr))
    report, J_lqr = results[True]
    assert report.lqr_start and report.cost <= J_lqr
    stale, _ = results[False]
    assert not stale.lqr_start and stale.cost > 2 * J_lqr


def test_a_finished_plan_is_kept_without_looking_at_the_lqr_plan():
    system = get_system("cartpole")
    mpc = MPCController(system, make_model(system), SolverSettings(max_iterations=50))
    calls = []
    plan = mpc.lqr_plan
    mpc.lqr_plan = lambda *a: calls.append(1) or plan(*a)
    first = mpc.solve(np.array([0.1, 0.0, 0.2, 0.0]), 0.0)
    assert first.converged and calls == [1]                # the cold start compares
    second = mpc.solve(first.X[1], system.dt)
    assert not second.lqr_start and calls == [1]           # a finished plan is trusted as it is


def test_lqr_plan_is_the_lqr_controller_rolled_out():
    from quattro_ros.control import LQRController
    system = get_system("cartpole")
    model = make_model(system)
    mpc = MPCController(system, model, SolverSettings())
    lqr = LQRController(model, system.lqr_cost, system.x_goal, system.u_goal, system.u_min, system.u_max)
    x = np.array([0.1, 0.0, 0.3, 0.0])
    Xref = np.tile(system.x_goal, (31, 1))
    _, U = mpc.lqr_plan(x, Xref)
    for t in range(30):
        np.testing.assert_allclose(U[t], lqr.command(x, Xref[t]), rtol=1e-12, atol=1e-12)
        x = model.step(x, U[t])


def test_mpc_refuses_bad_states():
    system = get_system("quadrotor")
    mpc = MPCController(system, make_model(system), SolverSettings(horizon=50, prompt_len=1))
    with pytest.raises(InputError, match="must have 12 elements"):
        mpc.solve(np.zeros(4))
    x = system.x_goal.copy()
    x[3] = np.nan
    with pytest.raises(InputError, match="non-finite values at indices \\[3\\]"):
        mpc.solve(x)


@pytest.mark.parametrize("name", ["cartpole", "quadrotor"])
def test_on_iteration_sees_every_nominal_and_exact_gains_match_the_solvers_pass(name):
    from quattro_ros.control.ilqr import exact_gains
    system = get_system(name)
    T = 20
    prob = problem_for(system, T)
    settings = SolverSettings(horizon=T)
    x0 = system.x_goal + np.random.default_rng(1).normal(scale=0.1, size=system.n)
    U0 = np.tile(system.u_goal, (T, 1))
    passes, seen = [], []
    plain = solve(prob, x0, U0, settings)
    res = solve(prob, x0, U0, settings, on_backward=lambda X, U, k, K: passes.append((X.copy(), k.copy(), K.copy())),
                on_iteration=lambda p, X, U, mu: seen.append((X.copy(), U.copy(), mu)))
    assert res.iterations == plain.iterations >= 2 and len(seen) == res.iterations == len(passes)
    np.testing.assert_array_equal(res.U, plain.U)
    for (X, U, mu), (Xb, k, K) in zip(seen, passes):
        np.testing.assert_array_equal(X, Xb)        # the hook sees the nominal the iteration starts from
        gains = exact_gains(prob, X, U, mu, settings)
        assert gains is not None
        np.testing.assert_allclose(gains[0], k, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(gains[1], K, rtol=1e-10, atol=1e-12)
