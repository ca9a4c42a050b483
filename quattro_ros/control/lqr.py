"""Infinite-horizon discrete LQR around the goal, and the paper's blend law."""
from __future__ import annotations

import numpy as np
from scipy.linalg import solve_discrete_are

from ..systems.base import DynamicsModel, QuadraticCost, check_vector


# The discount of the fallback DARE: modes that no input reaches and that do not decay (a robot's
# unactuated, undamped-in-position parts, such as a free puck beside an arm) make the plain DARE
# unsolvable; discounted, they count as decaying at 1 - LQR_DISCOUNT per step.
LQR_DISCOUNT = 1e-3


def riccati(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """P of the discrete algebraic Riccati equation; the discounted one (``LQR_DISCOUNT``) where the
    plain one has no finite solution (the pair is not stabilizable)."""
    try:
        return solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError):
        g = np.sqrt(1.0 - LQR_DISCOUNT)
        return solve_discrete_are(g * A, g * B, Q, R)


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """K [m, n] minimizing sum x^T Q x + u^T R u for x' = A x + B u, with u = -K x."""
    P = riccati(A, B, Q, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def lqr_terminal_cost(model: DynamicsModel, cost: QuadraticCost, x_goal, u_goal) -> QuadraticCost:
    """``cost`` with Qf replaced by the infinite-horizon LQR cost-to-go at (x_goal, u_goal).

    The solver's cost carries a factor 1/2 on every term, so P of the DARE for
    (Q, R) is the matching terminal weight as it is.
    """
    A, B = model.linearize(np.asarray(x_goal, dtype=np.float64)[None], np.asarray(u_goal, dtype=np.float64)[None])
    P = riccati(A[0], B[0], cost.Q, cost.R)
    return QuadraticCost(Q=cost.Q, R=cost.R, Qf=0.5 * (P + P.T))


class LQRController:
    """u = clip(u_goal - K (x - x_goal)), K from the model linearized at (x_goal, u_goal)."""

    def __init__(self, model: DynamicsModel, cost: QuadraticCost, x_goal, u_goal, u_min, u_max):
        self.x_goal = np.asarray(x_goal, dtype=np.float64)
        self.u_goal = np.asarray(u_goal, dtype=np.float64)
        self.u_min, self.u_max = np.asarray(u_min), np.asarray(u_max)
        A, B = model.linearize(self.x_goal[None], self.u_goal[None])
        self.K = lqr_gain(A[0], B[0], cost.Q, cost.R)
        self.n = self.x_goal.shape[0]

    def command(self, x, x_ref=None) -> np.ndarray:
        x = check_vector("LQR state", x, self.n)
        ref = self.x_goal if x_ref is None else x_ref
        return np.clip(self.u_goal - self.K @ (x - ref), self.u_min, self.u_max)


def blend_weight(J: float, eps_low: float, eps_high: float) -> float:
    """w = 0 for |J| <= eps_low, 1 for |J| >= eps_high, linear in between (paper eq. 16).

    A non-finite J gives w = 0: an MPC whose cost is unknown gets no say.
    """
    if not eps_high > eps_low >= 0:
        raise ValueError(f"need 0 <= eps_low < eps_high, got eps_low={eps_low}, eps_high={eps_high}")
    if not np.isfinite(J):
        return 0.0
    a = abs(J)
    if a <= eps_low:
        return 0.0
    if a >= eps_high:
        return 1.0
    return (a - eps_low) / (eps_high - eps_low)


def blend(u_mpc: np.ndarray, u_lqr: np.ndarray, w: float) -> np.ndarray:
    """u = w u_mpc + (1 - w) u_lqr."""
    return w * np.asarray(u_mpc) + (1.0 - w) * np.asarray(u_lqr)
