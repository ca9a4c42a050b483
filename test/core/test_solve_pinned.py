"""The solve's results pinned to the last digit: iterations, costs and stop reasons of MPC solves.

Short receding-horizon runs from the bench's starts (the cart-pole grid, the held-out quadrotor
starts), the plant being the analytic model itself, kicked every third solve, with each kind of
step the solver takes: exact iLQR, iLQR-TF with the shipped small models, chord steps on the last
solve's derivatives (``recycle_every``, ``recycle_steps``, ``recycle_check``), predicted stops the
recycled pass must confirm (``tf_confirm``), partial refreshes (``tf_refresh_iterations``), solves
cut short by ``max_iterations``, and a solve whose derivatives are wrong (no descent step). The
expected values were recorded from the solver before it was rewritten as named steps; a change in
any of them is a change of behaviour, not of form. The iLQR-TF cases were recorded again after two
deliberate changes (a solve that starts from the LQR plan runs exact iLQR; ``tf_confirm`` on by
default), the exact cases are as first recorded.
"""
import numpy as np
import pytest

from quattro_ros.control import MPCController, Problem, SolverSettings, solve
from quattro_ros.control.ilqr import StopReason
from quattro_ros.systems import get_system, make_model
from quattro_ros.tools.collect import cartpole_grid_starts, quadrotor_lhs_starts


def bench_start(system_name: str, index: int) -> np.ndarray:
    if system_name == "cartpole":
        return cartpole_grid_starts()[index]
    return quadrotor_lhs_starts(100, seed=1)[index]     # held out: the training data used seed 0


KICK = 0.05      # added to every state: a disturbance the next solve must answer with more than one step


def run(system_name: str, start: int, solves: int, model: str | None = None, **settings) -> list:
    """One record per MPC solve: (iterations, repr(cost), reason, fallbacks, recycled answers of
    rejected predictions, recycled first iteration, predicted iterations)."""
    system = get_system(system_name)
    plant = make_model(system)
    predictor = None
    s = SolverSettings(horizon=system.default_horizon, prompt_len=system.default_prompt_len, **settings)
    if model is not None:
        pytest.importorskip("torch")
        from quattro_ros.assembly.factory import default_model_path, make_predictor
        predictor = make_predictor(system, s, "torch", default_model_path(system_name).parent / model)
    mpc = MPCController(system, make_model(system), s, predictor)
    x, out = bench_start(system_name, start), []
    for i in range(solves):
        r = mpc.solve(x, i * system.dt)
        assert isinstance(r.reason, StopReason) and r.converged == r.reason.converged
        out.append((r.iterations, repr(r.cost), r.reason, r.fallbacks, r.recycled_fallbacks, r.recycled_first,
                    r.predicted_iterations))
        x = plant.step(x, r.u) + (KICK if i % 3 == 2 else 0.0)
    return out


CASES = {
    "cartpole_ilqr": dict(system_name="cartpole", start=0, solves=12),
    "cartpole_ilqr_chord": dict(system_name="cartpole", start=130, solves=12, recycle_every=1, recycle_steps=2),
    "quadrotor_ilqr": dict(system_name="quadrotor", start=3, solves=8),
    "quadrotor_ilqr_short": dict(system_name="quadrotor", start=41, solves=6, max_iterations=2),
    "quadrotor_ilqr_chord": dict(system_name="quadrotor", start=77, solves=10, recycle_every=1, recycle_steps=3),
    "cartpole_tf": dict(system_name="cartpole", start=440, solves=12, model="cartpole_small", solver="ilqr_tf"),
    "cartpole_tf_confirm": dict(system_name="cartpole", start=310, solves=12, model="cartpole_small",
                                solver="ilqr_tf", recycle_every=1, tf_confirm=True),
    "cartpole_tf_partial_refresh": dict(system_name="cartpole", start=0, solves=12, model="cartpole_small",
                                        solver="ilqr_tf", tf_refresh_every=3, tf_refresh_iterations=1),
    "quadrotor_tf": dict(system_name="quadrotor", start=3, solves=8, model="quadrotor_small", solver="ilqr_tf"),
    "quadrotor_tf_chord_confirm": dict(system_name="quadrotor", start=41, solves=10, model="quadrotor_small",
                                       solver="ilqr_tf", recycle_every=1, recycle_steps=2, tf_confirm=True),
    "quadrotor_tf_chord_confirm_unchecked": dict(system_name="quadrotor", start=41, solves=10,
                                                 model="quadrotor_small", solver="ilqr_tf", recycle_every=1,
                                                 recycle_steps=2, tf_confirm=True, recycle_check=False),
}

EXPECTED = {
    'cartpole_ilqr': [
        (5, '149.1705394759825', 'converged', 0, 0, False, 0),
        (4, '147.0709961347365', 'converged', 0, 0, False, 0),
        (3, '145.0054871761052', 'converged', 0, 0, False, 0),
        (10, '109.06980464470273', 'converged', 0, 0, False, 0),
        (2, '107.25728021917823', 'converged', 0, 0, False, 0),
        (2, '105.36447309844165', 'converged', 0, 0, False, 0),
        (7, '77.98435454608949', 'converged', 0, 0, False, 0),
        (2, '76.04945486640507', 'converged', 0, 0, False, 0),
        (2, '73.99272135866298', 'converged', 0, 0, False, 0),
        (6, '52.674929222583025', 'converged', 0, 0, False, 0),
        (1, '50.69103324009661', 'converged', 0, 0, False, 0),
        (1, '49.00290258483283', 'converged', 0, 0, False, 0),
    ],
    'cartpole_ilqr_chord': [
        (3, '31.495801334618225', 'converged', 0, 0, False, 0),
        (1, '30.741171290897437', 'converged', 0, 0, True, 0),
        (1, '29.96614411712146', 'converged', 0, 0, True, 0),
        (5, '16.100955763064157', 'converged', 0, 0, True, 0),
        (1, '15.426074187155084', 'converged', 0, 0, True, 0),
        (1, '14.727740532857267', 'converged', 0, 0, True, 0),
        (4, '6.25535119336964', 'converged', 0, 0, True, 0),
        (1, '5.608384883431681', 'converged', 0, 0, True, 0),
        (1, '5.204803018237104', 'converged', 0, 0, True, 0),
        (4, '1.5569073001942757', 'converged', 0, 0, True, 0),
        (1, '1.235239043953026', 'converged', 0, 0, True, 0),
        (1, '1.107309269466108', 'converged', 0, 0, True, 0),
    ],
    'cartpole_tf': [
        (5, '149.1705394759825', 'converged', 0, 0, False, 0),
        (2, '147.07699299986018', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 2),
        (2, '145.0139861508309', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 2),
        (9, '181.7985704609054', 'converged', 3, 2, False, 3),
        (3, '179.28937062745848', 'converged', 0, 0, False, 0),
        (2, '176.79510068767416', 'converged', 1, 1, False, 1),
        (9, '212.0452859511088', 'converged', 7, 7, False, 2),
        (3, '208.98154541515763', 'converged', 3, 2, False, 0),
        (2, '205.8598517825641', 'converged', 1, 0, False, 1),
        (6, '239.16899607238813', 'converged', 0, 0, False, 0),
        (3, '235.21319844565812', 'converged', 3, 3, False, 0),
        (2, '231.02990623382092', 'converged', 1, 0, False, 1),
    ],
    'cartpole_tf_confirm': [
        (3, '31.495801334618225', 'converged', 0, 0, False, 0),
        (1, '30.741171290897437', 'converged', 0, 0, True, 0),
        (1, '29.96614411712146', 'converged', 0, 0, True, 0),
        (7, '46.52051624930184', 'converged', 1, 0, True, 3),
        (2, '45.36736075898757', 'converged', 0, 0, True, 0),
        (1, '44.06634193849045', 'converged', 0, 0, True, 0),
        (7, '61.65771248387367', 'converged', 1, 0, True, 3),
        (2, '59.95405581052316', 'converged (predicted, confirmed by the recycled pass)', 0, 0, True, 1),
        (2, '58.16516833534328', 'converged (predicted, confirmed by the recycled pass)', 0, 0, True, 1),
        (5, '76.57632350134874', 'converged', 0, 0, True, 0),
        (2, '74.66989265770484', 'converged (predicted, confirmed by the recycled pass)', 0, 0, True, 1),
        (1, '72.68224498703012', 'converged', 0, 0, True, 0),
    ],
    'cartpole_tf_partial_refresh': [
        (5, '149.1705394759825', 'converged', 0, 0, False, 0),
        (2, '147.0753039789704', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 2),
        (4, '145.01196105902523', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 2),
        (10, '109.08541138491023', 'max_iterations', 1, 0, False, 3),
        (2, '107.27497857961448', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 2),
        (2, '105.36845706072855', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 1),
        (10, '77.98417742060518', 'converged', 1, 0, False, 3),
        (2, '76.0485104875812', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 2),
        (2, '73.99011872534679', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 1),
        (8, '52.67235681167916', 'converged', 1, 0, False, 3),
        (1, '50.68762142659124', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 1),
        (1, '48.99988516511796', 'converged', 0, 0, False, 0),
    ],
    'quadrotor_ilqr': [
        (4, '128.4168079928038', 'converged', 0, 0, False, 0),
        (1, '123.89776172982387', 'converged', 0, 0, False, 0),
        (1, '118.92684644713034', 'converged', 0, 0, False, 0),
        (5, '86.21531637668195', 'converged', 0, 0, False, 0),
        (1, '81.76553489453968', 'converged', 0, 0, False, 0),
        (1, '77.67288221450586', 'converged', 0, 0, False, 0),
        (5, '72.4937744200109', 'converged', 0, 0, False, 0),
        (1, '69.81580269068675', 'converged', 0, 0, False, 0),
    ],
    'quadrotor_ilqr_chord': [
        (3, '64.68306382968977', 'converged', 0, 0, False, 0),
        (1, '61.41530525605196', 'converged', 0, 0, True, 0),
        (1, '57.96262753189803', 'converged', 0, 0, True, 0),
        (5, '70.84000169962366', 'converged', 0, 0, True, 0),
        (1, '67.44490473071642', 'converged', 0, 0, True, 0),
        (1, '63.85223039076056', 'converged', 0, 0, True, 0),
        (7, '92.96743868904424', 'converged', 0, 0, True, 0),
        (1, '89.43662486913263', 'converged', 0, 0, True, 0),
        (1, '85.64033987992613', 'converged', 0, 0, True, 0),
        (6, '130.66752222711975', 'converged', 0, 0, True, 0),
    ],
    'quadrotor_ilqr_short': [
        (2, '97.05731795701425', 'max_iterations', 0, 0, False, 0),
        (2, '94.33898707109941', 'max_iterations', 0, 0, False, 0),
        (1, '91.57139349461404', 'converged', 0, 0, False, 0),
        (2, '82.66808748249024', 'max_iterations', 0, 0, False, 0),
        (2, '77.60631905073139', 'max_iterations', 0, 0, False, 0),
        (1, '74.16546856570912', 'converged', 0, 0, False, 0),
    ],
    'quadrotor_tf': [
        (4, '128.4168079928038', 'converged', 0, 0, False, 0),
        (1, '123.8980017979492', 'converged', 1, 1, False, 0),
        (1, '118.92544130893206', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 1),
        (8, '86.20788023727064', 'converged', 1, 0, False, 3),
        (1, '81.76343597599232', 'converged', 0, 0, False, 0),
        (1, '77.67580917180008', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 1),
        (8, '72.49617289250183', 'converged', 1, 0, False, 3),
        (1, '69.81832227287879', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 1),
    ],
    'quadrotor_tf_chord_confirm': [
        (5, '96.95115829838188', 'converged', 0, 0, False, 0),
        (1, '94.32490351239707', 'converged', 0, 0, True, 0),
        (1, '91.54924047864988', 'converged', 0, 0, True, 0),
        (5, '81.13477980589694', 'converged (predicted, confirmed by the recycled pass)', 0, 0, True, 2),
        (1, '77.84508087900772', 'converged', 0, 0, True, 0),
        (1, '74.28622094815047', 'converged', 0, 0, True, 0),
        (6, '78.92902564570495', 'converged (predicted, confirmed by the recycled pass)', 1, 0, True, 3),
        (1, '75.84116859624528', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 1),
        (1, '72.57463111150834', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 1),
        (5, '89.09342262957531', 'converged', 0, 0, True, 0),
    ],
    'quadrotor_tf_chord_confirm_unchecked': [
        (5, '96.95115829838188', 'converged', 0, 0, False, 0),
        (1, '94.32490351239707', 'converged', 0, 0, True, 0),
        (1, '91.54924047864988', 'converged', 0, 0, True, 0),
        (5, '81.13477980589694', 'converged (predicted, confirmed by the recycled pass)', 0, 0, True, 2),
        (1, '77.84508087900772', 'converged', 0, 0, True, 0),
        (1, '74.28622094815047', 'converged', 0, 0, True, 0),
        (6, '78.92902564570495', 'converged (predicted, confirmed by the recycled pass)', 1, 0, True, 3),
        (1, '75.84116859624528', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 1),
        (1, '72.57463111150834', 'converged (predicted, confirmed by the recycled pass)', 0, 0, False, 1),
        (5, '89.09342262957531', 'converged', 0, 0, True, 0),
    ],
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_mpc_solves_are_pinned(case):
    assert run(**CASES[case]) == EXPECTED[case]


class WrongDerivatives:
    """The cart-pole model with the input Jacobian's sign flipped: no exact step lowers the cost."""

    def __init__(self, model):
        self.model = model
        self.n, self.m, self.dt = model.n, model.m, model.dt

    def __getattr__(self, name):
        return getattr(self.model, name)

    def linearize(self, X, U):
        A, B = self.model.linearize(X, U)
        return A, -B


EXPECTED_NO_DESCENT = (15, '408.78935861962964', 'no descent step (regularization at its maximum)', False)


def test_a_solve_without_a_descent_step_is_pinned():
    system = get_system("cartpole")
    T = 30
    prob = Problem(WrongDerivatives(make_model(system)), system.cost, np.tile(system.x_goal, (T + 1, 1)),
                   np.tile(system.u_goal, (T, 1)), system.u_min, system.u_max)
    res = solve(prob, bench_start("cartpole", 0), np.zeros((T, 1)),
                SolverSettings(max_iterations=30, tolerance_abs=0.0))
    assert (res.iterations, repr(res.cost), res.reason, res.converged) == EXPECTED_NO_DESCENT

