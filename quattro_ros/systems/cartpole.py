"""Cart-pole: a cart on a frictionless rail with a pole on a hinge.

State ``x = [x, xdot, theta, thetadot]`` (m, m/s, rad, rad/s), ``theta = 0``
upright and positive when the pole tips toward +x; input ``u = [F]``, the cart
force in N. The pole is a uniform rod of half-length ``l`` (inertia m l^2 / 3
about its centre), as in sim_bridge/assets/cartpole.xml.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .base import BLEND_THRESHOLDS, QuadraticCost, System

# p = [cart mass, pole mass, pole half-length, gravity]
PARAMS = np.array([1.0, 0.1, 0.15, 9.81])
FORCE_LIMIT = 20.0  # N, the MJCF actuator's ctrlrange
STATE_NAMES = ("x", "xdot", "theta", "thetadot")
INPUT_NAMES = ("force",)


@nb.njit(cache=True)
def dynamics(x, u, p, out):
    mc, mp, l, g = p[0], p[1], p[2], p[3]
    M = mc + mp
    s, c = np.sin(x[2]), np.cos(x[2])
    w = x[3]
    temp = (u[0] + mp * l * w * w * s) / M
    D = l * (4.0 / 3.0 - mp * c * c / M)
    thdd = (g * s - c * temp) / D
    out[0] = x[1]
    out[1] = temp - mp * l * thdd * c / M
    out[2] = w
    out[3] = thdd


@nb.njit(cache=True)
def jacobian(x, u, p, out, fx, fu):
    # xdot from ``dynamics``: with four states the repeated sin and cos cost next to nothing.
    dynamics(x, u, p, out)
    mc, mp, l, g = p[0], p[1], p[2], p[3]
    M = mc + mp
    s, c = np.sin(x[2]), np.cos(x[2])
    w = x[3]
    temp = (u[0] + mp * l * w * w * s) / M
    dtemp_dth = mp * l * w * w * c / M
    dtemp_dw = 2.0 * mp * l * w * s / M
    dtemp_du = 1.0 / M
    D = l * (4.0 / 3.0 - mp * c * c / M)
    dD_dth = l * 2.0 * mp * c * s / M
    num = g * s - c * temp
    thdd = num / D
    dthdd_dth = ((g * c + s * temp - c * dtemp_dth) * D - num * dD_dth) / (D * D)
    dthdd_dw = -c * dtemp_dw / D
    dthdd_du = -c * dtemp_du / D
    k = mp * l / M
    fx[0, 1] = 1.0
    fx[1, 2] = dtemp_dth - k * (dthdd_dth * c - thdd * s)
    fx[1, 3] = dtemp_dw - k * c * dthdd_dw
    fx[2, 3] = 1.0
    fx[3, 2] = dthdd_dth
    fx[3, 3] = dthdd_dw
    fu[0, 0] = 0.0
    fu[1, 0] = dtemp_du - k * c * dthdd_du
    fu[2, 0] = 0.0
    fu[3, 0] = dthdd_du


def make_system() -> System:
    return System(
        name="cartpole",
        n=len(STATE_NAMES),
        m=len(INPUT_NAMES),
        dt=0.01,
        state_names=STATE_NAMES,
        input_names=INPUT_NAMES,
        u_min=np.array([-FORCE_LIMIT]),
        u_max=np.array([FORCE_LIMIT]),
        cost=QuadraticCost(Q=np.diag([5.0, 0.1, 10.0, 0.1]), R=np.array([[0.001]]),
                           Qf=np.diag([50.0, 6.0, 100.0, 0.1])),
        lqr_cost=QuadraticCost(Q=np.diag([1.0, 0.1, 10.0, 0.1]), R=np.array([[0.001]]),
                               Qf=np.diag([1.0, 0.1, 10.0, 0.1])),
        x_goal=np.zeros(4),
        u_goal=np.zeros(1),
        params=PARAMS.copy(),
        start=np.array([0.3, 0.0, 0.4, 0.0]),
        control_period=0.01,
        scenario_s=15.0,
        default_horizon=30,
        default_prompt_len=5,
        blend_thresholds=BLEND_THRESHOLDS,
        integrator="rk4",
    )
