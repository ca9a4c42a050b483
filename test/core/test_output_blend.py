"""One blend law for ``quattro sim --controller blend`` (``BlendPolicy``) and ``blender_node`` (``OutputBlend``)."""
import numpy as np
import pytest

from quattro_ros.control.blend import OutputBlend
from quattro_ros.systems import get_system


def test_the_thresholds_are_the_systems_unless_given_and_checked():
    s = get_system("cartpole")
    assert OutputBlend.thresholds(s) == s.blend_thresholds
    assert OutputBlend.thresholds(s, eps_high=2.0) == (s.blend_thresholds[0], 2.0)
    with pytest.raises(ValueError, match="need 0 <= eps_low < eps_high"):
        OutputBlend.thresholds(s, 3.0, 2.0)
    b = OutputBlend.for_system(s)
    assert b.eps == s.blend_thresholds
    with pytest.raises(ValueError):
        b.eps = (-1.0, 1.0)
    assert b.eps == s.blend_thresholds                       # a refused change changes nothing


def test_the_blend_is_linear_in_the_cost_between_the_thresholds_and_clipped():
    b = OutputBlend(np.array([-10.0]), np.array([10.0]), 1.0, 3.0)
    u_mpc, u_lqr = np.array([8.0]), np.array([2.0])
    assert b(u_mpc, u_lqr, 0.5) == (pytest.approx([2.0]), 0.0)
    u, w = b(u_mpc, u_lqr, 2.5)
    assert w == pytest.approx(0.75) and u == pytest.approx([6.5])
    assert b(u_mpc, u_lqr, -9.0)[1] == 1.0                   # |J|
    assert b(u_mpc, u_lqr, float("nan")) == (pytest.approx([2.0]), 0.0)
    assert b(np.array([30.0]), u_lqr, 5.0)[0] == pytest.approx([10.0])
    u, w = b(None, u_lqr, 5.0)                               # no MPC command: LQR alone
    assert u is u_lqr and w == 0.0


def test_blend_policy_blends_its_solve_with_lqr_by_the_shared_law():
    from types import SimpleNamespace

    from quattro_ros.assembly.factory import make_lqr, make_policy
    from quattro_ros.control.policies import BlendPolicy
    s = get_system("cartpole")
    lqr = make_lqr(s)
    x = np.array([0.0, 0.0, 0.2, 0.0])
    report = SimpleNamespace(u=np.array([7.0]), cost=0.5, Xref=np.tile(s.x_goal, (3, 1)), solve_ms=1.0, iterations=2,
                             converged=True, fallbacks=0, predicted_iterations=0, timings_ms={}, solver="ilqr",
                             backend="none")
    mpc = SimpleNamespace(system=s, solve=lambda x, t: report)
    law = OutputBlend(s.u_min, s.u_max, 0.0, 1.0)
    u, info = BlendPolicy(mpc, lqr, law).control(x, 0.0)
    u_lqr = lqr.command(x, s.x_goal)
    assert info["blend_weight"] == pytest.approx(0.5)
    assert u == pytest.approx(np.clip(0.5 * 7.0 + 0.5 * u_lqr, s.u_min, s.u_max))
    assert not np.allclose(u, u_lqr)
    policy, _, _ = make_policy("cartpole", "blend", warmup=False)        # quattro sim's: the system's thresholds
    assert policy.blend.eps == s.blend_thresholds
