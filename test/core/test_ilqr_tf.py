"""iLQR-TF in the solver: exact when the predictor is exact, and safe when it is not."""
import time
from types import SimpleNamespace

import numpy as np
import pytest

from quattro_ros.control import MPCController, PredictorError, Problem, SolverSettings, gains_to_tokens, solve
from quattro_ros.control.ilqr import (Fallback, Jacobians, PhaseTimer, Regularization, StepKind, backward,
                                      choose_steps, tf_step)
from quattro_ros.systems import QuadraticCost, get_system, make_model


class OraclePredictor:
    """Predicts exactly what the full backward pass would give (it runs one)."""

    name = "oracle"

    def __init__(self, problem, p):
        self.problem, self.p, self.calls = problem, p, 0

    def predict(self, x_err, prompt):
        self.calls += 1
        X = x_err + self.problem.Xref
        U = self.problem.model_U  # set by the test: the nominal inputs of this iteration
        T, m = U.shape
        n = X.shape[1]
        A, B = self.problem.model.linearize(X[:-1], U)
        k, K = np.zeros((T, m)), np.zeros((T, m, n))
        backward(self.problem, A, B, X, U, 1e-6, 0, k, K)
        np.testing.assert_allclose(prompt, gains_to_tokens(k[T - self.p:], K[T - self.p:]), rtol=1e-9, atol=1e-12)
        return gains_to_tokens(k[:T - self.p], K[:T - self.p])


class BrokenPredictor:
    name = "broken"

    def __init__(self, mode, T, p, token):
        self.mode, self.T, self.p, self.token = mode, T, p, token

    def predict(self, x_err, prompt):
        if self.mode == "raise":
            raise RuntimeError("device unplugged")
        if self.mode == "nan":
            return np.full((self.T - self.p, self.token), np.nan)
        if self.mode == "shape":
            return np.zeros((3, self.token))
        if self.mode == "slow":
            time.sleep(0.02)
            return np.zeros((self.T - self.p, self.token))
        if self.mode == "wrong":  # finite, right shape, but pushes the wrong way
            return np.full((self.T - self.p, self.token), 50.0)
        raise AssertionError(self.mode)


CHORD, CONFIRM, PREDICTED, RECYCLED, EXACT = (StepKind.CHORD, StepKind.CONFIRM, StepKind.PREDICTED,
                                             StepKind.RECYCLED, StepKind.EXACT)


@pytest.mark.parametrize("state, it, expected", [
    ({}, 0, (EXACT,)),
    ({"chording": True}, 1, (CHORD, EXACT)),
    ({"chording": True}, 2, (EXACT,)),                                # recycle_steps=2 chord steps at most
    ({"predicting": True}, 0, (PREDICTED, RECYCLED, EXACT)),
    ({"predicting": True, "tf_recycle": False}, 0, (PREDICTED, EXACT)),
    ({"predicting": True, "exact_first": 1}, 0, (EXACT,)),
    ({"predicting": True, "chording": True}, 0, (CHORD, PREDICTED, EXACT)),   # no second pass on those derivatives
    ({"predicting": True, "confirming": True, "chording": True}, 1, (CONFIRM, PREDICTED, EXACT)),
    ({"predicting": True, "predicted_iterations": 3}, 3, (EXACT,)),   # tf_max_predicted=3: finish exact
])
def test_choose_steps_orders_the_kinds_of_step(state, it, expected):
    state = dict(state)
    settings = SolverSettings(solver="ilqr_tf", recycle_steps=2, tf_max_predicted=3,
                              tf_recycle=state.pop("tf_recycle", True))
    result = SimpleNamespace(predicted_iterations=state.pop("predicted_iterations", 0), fallbacks=0,
                             fallback_reasons=[])
    s = SimpleNamespace(**{"settings": settings, "result": result, "predicting": False, "chording": False,
                           "confirming": False, "exact_first": 0, **state})
    assert choose_steps(s, it) == expected
    if result.predicted_iterations >= settings.tf_max_predicted:     # counted as a fallback, with its reason
        assert not s.predicting and result.fallbacks == 1 and "finishing with exact" in result.fallback_reasons[0]
    else:
        assert result.fallbacks == 0


def cartpole_problem(T=30):
    system = get_system("cartpole")
    model = make_model(system)
    prob = Problem(model, system.cost, np.tile(system.x_goal, (T + 1, 1)), np.tile(system.u_goal, (T, 1)),
                   system.u_min, system.u_max)
    return system, prob


def test_ilqr_tf_with_an_exact_predictor_reproduces_ilqr():
    system, prob = cartpole_problem()
    x0 = np.array([0.2, 0.0, 0.3, 0.0])
    settings = SolverSettings(max_iterations=1, solver="ilqr_tf", prompt_len=5)
    U = np.zeros((30, 1))
    exact = solve(prob, x0, U, settings.replace(solver="ilqr"))
    oracle = OraclePredictor(prob, 5)
    prob.model_U = U
    tf = solve(prob, x0, U, settings, oracle)
    assert oracle.calls == 1 and tf.fallbacks == 0 and tf.predicted_iterations == 1
    np.testing.assert_allclose(tf.U, exact.U, rtol=1e-9, atol=1e-12)
    assert tf.cost == pytest.approx(exact.cost, rel=1e-12)


@pytest.mark.parametrize("mode", ["raise", "nan", "shape", "slow"])
def test_failing_predictions_fall_back_to_the_exact_pass(mode):
    system, prob = cartpole_problem()
    x0 = np.array([0.2, 0.0, 0.3, 0.0])
    settings = SolverSettings(max_iterations=5, solver="ilqr_tf", prompt_len=5, predictor_budget_ms=5.0,
                              tf_recycle=False)
    exact = solve(prob, x0, np.zeros((30, 1)), settings.replace(solver="ilqr"))
    res = solve(prob, x0, np.zeros((30, 1)), settings, BrokenPredictor(mode, 30, 5, 5))
    assert res.fallbacks == res.iterations and res.predicted_iterations == 0 and res.recycled_fallbacks == 0
    assert len(res.fallback_reasons) == res.fallbacks
    # With every iteration on the exact pass, the result is exact iLQR's.
    np.testing.assert_allclose(res.U, exact.U, rtol=1e-9, atol=1e-12)
    expected = {"raise": "device unplugged", "nan": "non-finite", "shape": "shape", "slow": "budget"}[mode]
    assert expected in res.fallback_reasons[0]


def test_wrong_predictions_never_raise_the_cost():
    system, prob = cartpole_problem()
    x0 = np.array([0.2, 0.0, 0.3, 0.0])
    settings = SolverSettings(max_iterations=5, solver="ilqr_tf", prompt_len=5)
    res = solve(prob, x0, np.zeros((30, 1)), settings, BrokenPredictor("wrong", 30, 5, 5))
    # Garbage gains either find no step >= tf_min_alpha, or stall: the exact pass takes over.
    assert res.fallbacks >= 1
    assert all("lowered the cost with the predicted gains" in r or "predicted iterations" in r
               for r in res.fallback_reasons)
    assert res.predicted_iterations <= settings.tf_max_predicted
    assert res.cost < res.initial_cost and np.isfinite(res.cost)
    assert np.all(res.U <= system.u_max) and np.all(res.U >= system.u_min)


def test_stalled_predictions_hand_over_to_exact_ilqr():
    """A predictor that only ever makes tiny progress cannot hold a solve for max_iterations."""
    system, prob = cartpole_problem()

    class Timid:
        """Exact K, but only 2% of the exact k: every step lowers the cost, by little."""

        name = "timid"

        def predict(self, x_err, prompt):
            X = x_err + prob.Xref
            U = np.zeros((30, 1))
            for t in range(30):  # recover the nominal inputs from the states (m = 1, Newton)
                for _ in range(6):
                    r = prob.model.step(X[t], U[t]) - X[t + 1]
                    _, B = prob.model.linearize(X[t:t + 1], U[t:t + 1])
                    U[t] -= np.linalg.solve(B[0].T @ B[0], B[0].T @ r)
            A, B = prob.model.linearize(X[:-1], U)
            k, K = np.zeros((30, 1)), np.zeros((30, 1, 4))
            backward(prob, A, B, X, U, 1e-6, 0, k, K)
            return gains_to_tokens(0.02 * k[:25], K[:25])

    x0 = np.array([0.2, 0.0, 0.3, 0.0])
    settings = SolverSettings(max_iterations=10, solver="ilqr_tf", prompt_len=5, tf_max_predicted=3)
    exact = solve(prob, x0, np.zeros((30, 1)), settings.replace(solver="ilqr"))
    res = solve(prob, x0, np.zeros((30, 1)), settings, Timid())
    assert res.predicted_iterations == 3
    assert any("predicted iterations" in r for r in res.fallback_reasons)
    assert res.converged and res.cost <= exact.cost * (1 + 1e-6)


def test_mpc_reports_fallbacks_and_backend():
    system = get_system("cartpole")
    mpc = MPCController(system, make_model(system), SolverSettings(solver="ilqr_tf"),
                        predictor=BrokenPredictor("raise", 30, 5, 5))
    cold = mpc.solve(np.array([0.1, 0, 0.2, 0]))          # from the LQR plan: exact (see the test below)
    r = mpc.solve(cold.X[1], system.dt)
    assert r.solver == "ilqr_tf" and r.backend == "broken" and r.fallbacks >= 1
    assert np.all(np.isfinite(r.u))
    # Switching the solver at run time takes effect at the next solve.
    mpc.set_settings(mpc.settings.replace(solver="ilqr"))
    r2 = mpc.solve(r.X[1], system.dt)
    assert r2.solver == "ilqr" and r2.fallbacks == 0 and r2.backend == "none"


def test_a_solve_from_the_lqr_plan_is_exact_and_the_next_predicts():
    """The LQR plan is no nominal the predictor learned from: predicted steps from it stall and pass the
    stopping test (the quadrotor's cold starts ended up to 4.5 % above exact iLQR in closed loop), so a
    solve that starts from it runs exact iLQR; the next, from that finished plan, predicts again."""
    system = get_system("cartpole")
    _, prob = cartpole_problem()

    class Counting(OraclePredictor):
        def predict(self, x_err, prompt):
            self.calls += 1
            return np.zeros((25, 5))

    predictor = Counting(prob, 5)
    mpc = MPCController(system, make_model(system), SolverSettings(solver="ilqr_tf", tf_refresh_every=0),
                        predictor=predictor)
    exact = MPCController(system, make_model(system), SolverSettings(tf_refresh_every=0))
    cold, reference = mpc.solve(np.array([0.1, 0, 0.2, 0]), 0.0), exact.solve(np.array([0.1, 0, 0.2, 0]), 0.0)
    assert cold.lqr_start and cold.converged and predictor.calls == 0
    assert (cold.solver, cold.backend, cold.refresh) == ("ilqr", "none", False)
    np.testing.assert_array_equal(cold.U, reference.U)
    warm = mpc.solve(cold.X[1], system.dt)
    assert not warm.lqr_start and warm.solver == "ilqr_tf" and predictor.calls >= 1


def test_predictor_error_type_is_a_runtime_error():
    assert issubclass(PredictorError, RuntimeError)


def test_phase_time_lands_in_its_phase(monkeypatch):
    """The solver's phase timer: a 20 ms prediction is charged to ``predict``, not elsewhere. On a clock
    that only the predictor's sleep moves, so that the machine's load cannot change the answer."""
    import quattro_ros.control.ilqr as ilqr_module
    now = [0.0]
    monkeypatch.setattr(ilqr_module.time, "perf_counter", lambda: now[0])
    monkeypatch.setattr(time, "sleep", lambda s: now.__setitem__(0, now[0] + s))
    system, prob = cartpole_problem()
    settings = SolverSettings(max_iterations=1, solver="ilqr_tf", prompt_len=5)
    res = solve(prob, np.array([0.2, 0.0, 0.3, 0.0]), np.zeros((30, 1)), settings,
                BrokenPredictor("slow", 30, 5, 5))
    assert res.timings_ms["predict"] == pytest.approx(20.0)
    assert all(res.timings_ms[p] == 0.0 for p in ("linearize", "backward", "forward"))


def test_a_prompt_that_is_not_positive_definite_falls_back_without_asking_the_predictor():
    system, prob = cartpole_problem()
    prob.cost = QuadraticCost(Q=system.cost.Q, R=-np.eye(1), Qf=system.cost.Qf)   # Quu < 0 at mu = 0
    X = prob.model.rollout(np.array([0.2, 0.0, 0.3, 0.0]), np.zeros((30, 1)))
    U = np.zeros((30, 1))
    settings = SolverSettings(solver="ilqr_tf", prompt_len=5, mu_init=1e-8)
    predictor = OraclePredictor(prob, 5)
    step = tf_step(prob, Jacobians(prob.model, 30), X, U, 1.0, Regularization(settings), np.zeros((30, 1)),
                   np.zeros((30, 1, 4)), predictor, settings, PhaseTimer())
    assert isinstance(step, Fallback) and "not positive definite" in step.reason
    assert predictor.calls == 0


def test_a_periodic_exact_refresh_reports_exact_ilqr():
    system = get_system("cartpole")
    _, prob = cartpole_problem()

    class Counting(OraclePredictor):
        def predict(self, x_err, prompt):
            self.calls += 1
            return np.zeros((25, 5))

    predictor = Counting(prob, 5)
    mpc = MPCController(system, make_model(system), SolverSettings(solver="ilqr_tf", tf_refresh_every=3),
                        predictor=predictor)
    cold = mpc.solve(np.array([0.1, 0, 0.2, 0]), 0.0)        # from the LQR plan: exact, and no refresh
    first = mpc.solve(cold.X[1], system.dt)
    calls = predictor.calls
    second = mpc.solve(first.X[1], 2 * system.dt)
    assert calls >= 1 and predictor.calls == calls                   # the refresh never asked the predictor
    assert (cold.solver, cold.lqr_start, cold.refresh) == ("ilqr", True, False)
    assert (first.solver, first.backend, first.refresh) == ("ilqr_tf", "oracle", False)
    assert (second.solver, second.backend, second.refresh) == ("ilqr", "none", True)
    assert second.fallbacks == 0


def test_a_partial_refresh_runs_its_first_iterations_exact_then_predicts():
    """``tf_refresh_iterations=1``: the refresh solve's first iteration is the exact pass (the
    predictor is not asked for it), later iterations of that solve are predicted again."""
    system = get_system("cartpole")
    _, prob = cartpole_problem()
    asked = []

    class Recording(OraclePredictor):
        def predict(self, x_err, prompt):
            asked.append(self.iteration)
            return np.zeros((25, 5))

    predictor = Recording(prob, 5)
    settings = SolverSettings(solver="ilqr_tf", tf_refresh_every=1, tf_refresh_iterations=1, tolerance=1e-12,
                              tolerance_abs=0.0, max_iterations=3)
    mpc = MPCController(system, make_model(system), settings, predictor=predictor)
    mpc._start = lambda problem, x, U0: (U0, None, False)    # the hover start: a solve from the LQR plan is exact
    from quattro_ros.control import ilqr
    original = ilqr.tf_step
    iterations = []

    def counting_tf_step(*args, **kwargs):
        predictor.iteration = len(iterations)
        iterations.append("tf")
        return original(*args, **kwargs)

    ilqr.tf_step = counting_tf_step
    try:
        report = mpc.solve(np.array([0.1, 0, 0.2, 0]), 0.0)
    finally:
        ilqr.tf_step = original
    assert report.refresh and report.solver == "ilqr_tf"
    assert report.iterations >= 2
    # iteration 0 was exact: tf_step ran only from iteration 1 on, once per later iteration
    assert 1 <= len(iterations) <= report.iterations - 1
    with pytest.raises(Exception, match="tf_refresh_iterations"):
        SolverSettings(tf_refresh_iterations=-1)


class CountingModel:
    """A model that counts the steps it linearizes (the cost recycling saves) and the line search's
    closed-loop rollouts."""

    def __init__(self, model):
        self.model, self.linearized, self.rollouts = model, 0, 0

    def linearize(self, X, U):
        self.linearized += len(U)
        return self.model.linearize(X, U)

    def rollout_feedback(self, *args):
        self.rollouts += 1
        return self.model.rollout_feedback(*args)

    def __getattr__(self, name):
        return getattr(self.model, name)


def _counting_problem():
    system, prob = cartpole_problem()
    counted = Problem(CountingModel(prob.model), prob.cost, prob.Xref, prob.Uref, prob.u_min, prob.u_max)
    return system, prob, counted


X0 = np.array([0.2, 0.0, 0.3, 0.0])


def test_a_rejected_prediction_is_answered_by_recycled_derivatives_without_linearizing_the_horizon():
    """Recycled derivatives of this very trajectory make the recycled step the exact step, at the
    price of the prompt's linearization only."""
    system, prob, counted = _counting_problem()
    settings = SolverSettings(max_iterations=1, solver="ilqr_tf", prompt_len=5)
    first_exact = solve(prob, X0, np.zeros((30, 1)), settings.replace(solver="ilqr"))
    prior = first_exact.jacobians.shifted(0)               # linearized along the same initial rollout
    res = solve(counted, X0, np.zeros((30, 1)), settings, BrokenPredictor("raise", 30, 5, 5), prior=prior)
    assert (res.fallbacks, res.recycled_fallbacks, res.predicted_iterations) == (1, 1, 0)
    assert counted.model.linearized == 5
    np.testing.assert_allclose(res.U, first_exact.U, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("case", ["no prior", "recycling off", "misleading prior"])
def test_the_exact_pass_answers_when_recycling_cannot(case):
    system, prob, counted = _counting_problem()
    settings = SolverSettings(max_iterations=1, solver="ilqr_tf", prompt_len=5)
    first_exact = solve(prob, X0, np.zeros((30, 1)), settings.replace(solver="ilqr"))
    A, B = first_exact.jacobians.shifted(0)
    prior = {"no prior": None, "recycling off": (A, B), "misleading prior": (A, -B)}[case]
    if case == "recycling off":
        settings = settings.replace(tf_recycle=False)
    res = solve(counted, X0, np.zeros((30, 1)), settings, BrokenPredictor("raise", 30, 5, 5), prior=prior)
    assert (res.fallbacks, res.recycled_fallbacks) == (1, 0)
    assert counted.model.linearized == 30                  # the prompt, then the 25 steps still missing
    np.testing.assert_allclose(res.U, first_exact.U, rtol=1e-9, atol=1e-12)


def test_exact_ilqr_never_uses_a_prior():
    system, prob, counted = _counting_problem()
    settings = SolverSettings(max_iterations=1, solver="ilqr")
    first_exact = solve(prob, X0, np.zeros((30, 1)), settings)
    A, B = first_exact.jacobians.shifted(0)
    res = solve(counted, X0, np.zeros((30, 1)), settings, prior=(A, -B))
    assert counted.model.linearized == 30 and res.recycled_fallbacks == 0
    np.testing.assert_allclose(res.U, first_exact.U, rtol=1e-9, atol=1e-12)


def test_the_mpc_recycles_the_last_solves_derivatives_shifted_and_forgets_them_on_reset():
    system = get_system("cartpole")
    model = CountingModel(make_model(system))
    mpc = MPCController(system, model, SolverSettings(solver="ilqr_tf", tf_refresh_every=0),
                        predictor=BrokenPredictor("raise", 30, 5, 5))
    mpc._start = lambda problem, x, U0: (U0, None, False)    # the hover start: a solve from the LQR plan is exact
    first = mpc.solve(X0, 0.0)
    # Every prediction fails. The first iteration has nothing to recycle: the whole horizon is linearized.
    assert first.fallbacks == first.iterations and first.recycled_fallbacks < first.fallbacks
    model.linearized = 0
    second = mpc.solve(first.X[1], system.dt)
    # The last solve's derivatives, shifted by one step, answer the first rejected prediction.
    assert second.recycled_fallbacks >= 1 and model.linearized < 30 * second.iterations
    mpc.reset()                                                # the plant jumped: nothing to recycle
    third = mpc.solve(X0, 0.0)
    assert third.recycled_fallbacks == first.recycled_fallbacks
    np.testing.assert_allclose(third.U, first.U, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("solver", ["ilqr", "ilqr_tf"])
def test_a_recycled_first_iteration_takes_the_exact_step_without_linearizing(solver):
    """Derivatives of this very trajectory make the recycled first iteration the exact first step,
    for either solver, with nothing linearized."""
    system, prob, counted = _counting_problem()
    settings = SolverSettings(max_iterations=1, solver=solver, prompt_len=5)
    first_exact = solve(prob, X0, np.zeros((30, 1)), settings.replace(solver="ilqr"))
    predictor = BrokenPredictor("raise", 30, 5, 5) if solver == "ilqr_tf" else None
    res = solve(counted, X0, np.zeros((30, 1)), settings, predictor, prior=first_exact.jacobians.shifted(0),
                recycled_first=True)
    assert res.recycled_first and counted.model.linearized == 0
    assert (res.fallbacks, res.predicted_iterations) == (0, 0)
    np.testing.assert_allclose(res.U, first_exact.U, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("case", ["no prior", "misleading prior"])
def test_a_recycled_first_iteration_that_fails_linearizes_as_usual(case):
    system, prob, counted = _counting_problem()
    settings = SolverSettings(max_iterations=1, solver="ilqr")
    first_exact = solve(prob, X0, np.zeros((30, 1)), settings)
    A, B = first_exact.jacobians.shifted(0)
    prior = None if case == "no prior" else (A, -B)
    res = solve(counted, X0, np.zeros((30, 1)), settings, prior=prior, recycled_first=True)
    assert not res.recycled_first and counted.model.linearized == 30
    np.testing.assert_allclose(res.U, first_exact.U, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("steps", [1, 2, 3])
def test_recycle_steps_runs_that_many_chord_steps_before_linearizing(steps):
    """The prior answers the first ``recycle_steps`` iterations (each a step that lowers the cost),
    nothing linearized; the iteration after them linearizes the whole horizon."""
    system, prob, counted = _counting_problem()
    settings = SolverSettings(max_iterations=steps + 1, solver="ilqr", recycle_steps=steps, tolerance=1e-12,
                              tolerance_abs=0.0)
    prior = solve(prob, X0, np.zeros((30, 1)), settings.replace(max_iterations=1)).jacobians.shifted(0)
    costs = []
    res = solve(counted, X0, np.zeros((30, 1)), settings, prior=prior, recycled_first=True,
                on_iteration=lambda problem, X, U, mu: costs.append((counted.model.linearized, U.copy())))
    assert res.recycled_first and res.iterations == steps + 1
    assert [n for n, _ in costs] == [0] * (steps + 1)          # no linearization before iteration steps + 1
    assert counted.model.linearized == 30
    assert all(not np.allclose(a, b) for (_, a), (_, b) in zip(costs, costs[1:]))   # every recycled step was taken


def test_recycling_stops_at_the_first_step_it_cannot_take():
    system, prob, counted = _counting_problem()
    settings = SolverSettings(max_iterations=2, solver="ilqr", recycle_steps=5, tolerance=1e-12, tolerance_abs=0.0)
    A, B = solve(prob, X0, np.zeros((30, 1)), settings.replace(max_iterations=1)).jacobians.shifted(0)
    res = solve(counted, X0, np.zeros((30, 1)), settings, prior=(A, -B), recycled_first=True)
    # The misleading prior fails at once: both iterations linearize (none falls back on the
    # first iteration's derivatives as if they were the prior's).
    assert not res.recycled_first and counted.model.linearized == 60
    for bad in (0, True, 1.5):
        with pytest.raises(Exception, match="recycle_steps"):
            SolverSettings(recycle_steps=bad)


def test_recycle_check_ends_a_chord_solve_whose_pass_expects_no_decrease_worth_the_test():
    """Near the optimum the first chord step leaves a gap the stopping test sees in dJ, but the
    second one's backward pass expects too little to try: the solve ends without its forward pass,
    at a cost within the stopping test of the solve that runs it."""
    x0 = np.array([0.01, 0.0, 0.01, 0.0])
    settings = SolverSettings(max_iterations=4, solver="ilqr", recycle_steps=3)
    runs = {}
    for check in (True, False):
        system, prob, counted = _counting_problem()
        prior = solve(prob, x0, np.zeros((30, 1)), settings.replace(max_iterations=1)).jacobians.shifted(0)
        res = solve(counted, x0, np.zeros((30, 1)), settings.replace(recycle_check=check), prior=prior,
                    recycled_first=True)
        assert res.converged and counted.model.linearized == 0
        runs[check] = res, counted.model.rollouts
    (checked, rollouts_checked), (unchecked, rollouts_unchecked) = runs[True], runs[False]
    assert "expects no decrease" in checked.reason and unchecked.reason == "converged"
    assert checked.iterations == unchecked.iterations - 1 and rollouts_checked < rollouts_unchecked
    assert abs(checked.cost - unchecked.cost) <= max(settings.tolerance * unchecked.cost, settings.tolerance_abs)
    with pytest.raises(Exception, match="recycle_check"):
        SolverSettings(recycle_check="yes")


def test_recycle_check_leaves_chord_steps_that_expect_a_decrease_alone():
    system, prob = cartpole_problem()
    settings = SolverSettings(max_iterations=4, solver="ilqr", recycle_steps=3)
    prior = solve(prob, X0, np.zeros((30, 1)), settings.replace(max_iterations=1)).jacobians.shifted(0)
    a, b = (solve(prob, X0, np.zeros((30, 1)), settings.replace(recycle_check=c), prior=prior, recycled_first=True)
            for c in (True, False))
    assert a.iterations == b.iterations == 4
    np.testing.assert_array_equal(a.U, b.U)


def test_a_rejected_prediction_after_a_failed_chord_step_linearizes_without_retrying_the_same_pass():
    """The chord step on a misleading prior fails, then the prediction: the recycled pass on those
    same derivatives is not tried again (only the prompt's are newer); the exact pass answers."""
    system, prob, counted = _counting_problem()
    settings = SolverSettings(max_iterations=1, solver="ilqr_tf", prompt_len=5)
    first_exact = solve(prob, X0, np.zeros((30, 1)), settings.replace(solver="ilqr"))
    solve(counted, X0, np.zeros((30, 1)), settings.replace(solver="ilqr"))    # the exact iteration alone
    exact_rollouts = counted.model.rollouts
    counted.model.rollouts = counted.model.linearized = 0
    A, B = first_exact.jacobians.shifted(0)
    res = solve(counted, X0, np.zeros((30, 1)), settings, BrokenPredictor("raise", 30, 5, 5), prior=(A, -B),
                recycled_first=True)
    assert not res.recycled_first and (res.fallbacks, res.recycled_fallbacks) == (1, 0)
    assert counted.model.linearized == 30
    assert counted.model.rollouts == len(settings.tf_alphas) + exact_rollouts   # the chord step's, then the exact one's
    np.testing.assert_allclose(res.U, first_exact.U, rtol=1e-9, atol=1e-12)


def test_the_mpc_recycles_at_the_start_of_every_nth_solve_only():
    system = get_system("cartpole")
    model = CountingModel(make_model(system))
    mpc = MPCController(system, model, SolverSettings(solver="ilqr", recycle_every=2))
    x, reports = X0, []
    for i in range(6):
        model.linearized = 0
        r = mpc.solve(x, i * system.dt)
        reports.append((r.recycled_first, model.linearized))
        x = r.X[1]
    # Solve 1 has no earlier derivatives; solves 2, 4, 6 start on the last solve's, shifted by one step.
    assert [f for f, _ in reports] == [False, True, False, True, False, True]
    assert all(n >= 30 for f, n in reports if not f)
    assert all(n < 30 * 10 for f, n in reports if f)
    assert any(n == 0 for f, n in reports if f)        # near the optimum the recycled step is the whole solve
    with pytest.raises(Exception, match="recycle_every"):
        SolverSettings(recycle_every=-1)
    with pytest.raises(Exception, match="recycle_every"):
        SolverSettings(recycle_every=True)


class AtOptimumPredictor:
    """Predicts zero gains: at the goal, where the plan is optimal, they are right; away from it the
    line search rejects them."""

    name = "zeros"

    def predict(self, x_err, prompt):
        return np.zeros((x_err.shape[0] - 1 - prompt.shape[0], prompt.shape[1]))


def test_after_a_reset_an_ilqr_tf_mpc_that_recycles_linearizes_once_and_recycles_again():
    """Predicted iterations linearize the prompt only: without one exact iteration after a reset, a
    plan at the optimum would never again have the whole horizon's derivatives to recycle."""
    system = get_system("cartpole")
    model = CountingModel(make_model(system))
    mpc = MPCController(system, model, SolverSettings(solver="ilqr_tf", tf_refresh_every=0, recycle_every=1),
                        predictor=AtOptimumPredictor())
    x_goal = system.x_goal
    for reset in (False, True):
        if reset:
            mpc.reset()
        reports = []
        for i in range(4):
            model.linearized = 0
            reports.append((mpc.solve(x_goal, i * system.dt), model.linearized))
        first, n_first = reports[0]
        assert not first.recycled_first and n_first == 30          # one exact iteration: the whole horizon
        assert all(r.recycled_first and n == 0 and r.converged for r, n in reports[1:])


@pytest.mark.parametrize("solver", ["ilqr", "ilqr_tf"])
def test_a_solve_at_the_optimum_stops_at_once_without_raising_mu(solver):
    """At the goal no step lowers the cost (rounding decides): the first iteration keeps the plan as
    converged instead of raising the regularization to its maximum, for either solver."""
    system, prob = cartpole_problem()
    counted = Problem(CountingModel(prob.model), prob.cost, prob.Xref, prob.Uref, prob.u_min, prob.u_max)
    predictor = AtOptimumPredictor() if solver == "ilqr_tf" else None
    U0 = np.tile(system.u_goal, (30, 1))
    res = solve(counted, system.x_goal, U0, SolverSettings(solver=solver), predictor)
    assert res.converged and res.iterations == 1 and res.cost == 0.0
    np.testing.assert_array_equal(res.U, U0)
    assert res.reason.startswith("converged (no step lowered the cost")
    # Away from it the exact pass expects a decrease: not a stop, the solve goes on to its optimum.
    away = solve(prob, X0, U0, SolverSettings(solver=solver), predictor)
    assert away.converged and away.iterations > 1 and away.cost < away.initial_cost


class TimidPredictor(OraclePredictor):
    """The exact gains with the feed-forward term shrunk: every predicted step lowers the cost a little,
    by less than the stopping test, far from the optimum."""

    name = "timid"

    def predict(self, x_err, prompt):
        tokens = super().predict(x_err, prompt)
        tokens[:, :self.problem.model.m] *= 1e-4
        return tokens


@pytest.mark.parametrize("confirm", [False, True])
def test_tf_confirm_keeps_a_stalled_prediction_from_ending_the_solve(confirm):
    system, prob = cartpole_problem()
    exact = solve(prob, X0, np.zeros((30, 1)), SolverSettings(solver="ilqr"))
    predictor = TimidPredictor(prob, 5)

    def on_iteration(problem, X, U, mu):
        prob.model_U = U                        # the oracle's nominal inputs

    # Cover the whole horizon once (an exact first iteration), as an MPC solve that recycles does.
    res = solve(prob, X0, np.zeros((30, 1)), SolverSettings(solver="ilqr_tf", tf_confirm=confirm, prompt_len=5,
                                                             tf_max_predicted=10, max_iterations=30),
                predictor, exact_first=1, on_iteration=on_iteration)
    assert res.converged and res.predicted_iterations >= 1
    if confirm:
        assert res.cost <= exact.cost * (1 + 1e-4), (res.cost, exact.cost, res.reason)
    else:
        assert res.cost > exact.cost * 1.01, (res.cost, exact.cost)    # stalled where the prediction stopped
    with pytest.raises(Exception, match="tf_confirm"):
        SolverSettings(tf_confirm=1)


def test_a_confirmed_stop_costs_one_backward_pass_and_no_iteration():
    """At the goal the predicted step keeps the plan; with tf_confirm the full pass on the prior's
    derivatives agrees, and the solve stops with nothing more linearized and no step counted."""
    system, prob, counted = _counting_problem()
    U0 = np.tile(system.u_goal, (30, 1))
    exact = solve(prob, system.x_goal, U0, SolverSettings(solver="ilqr"))
    rollouts = []
    counted.model.rollout_feedback = lambda *a: rollouts.append(1) or prob.model.rollout_feedback(*a)
    res = solve(counted, system.x_goal, U0, SolverSettings(solver="ilqr_tf", tf_confirm=True, prompt_len=5),
                AtOptimumPredictor(), prior=exact.jacobians.shifted(0))
    assert res.converged and res.reason == "converged (predicted, confirmed by the recycled pass)"
    assert (res.iterations, res.predicted_iterations, counted.model.linearized) == (1, 1, 5)
    assert len(rollouts) == len(SolverSettings().tf_alphas)     # the predicted step's line search only


def test_shifted_derivatives_move_one_step_per_elapsed_step_and_repeat_the_last():
    system = get_system("cartpole")
    A = np.random.default_rng(0).normal(size=(30, 4, 4))
    B = np.random.default_rng(1).normal(size=(30, 4, 1))
    jac = Jacobians(make_model(system), 30, (A, B))
    A1, B1 = jac.shifted(1)
    np.testing.assert_array_equal(A1[:-1], A[1:])
    np.testing.assert_array_equal(A1[-1], A[-1])
    np.testing.assert_array_equal(B1[:-1], B[1:])
    assert jac.shifted(30) is None and jac.shifted(-1) is None
    assert Jacobians(make_model(system), 30).shifted(0) is None     # nothing linearized yet
