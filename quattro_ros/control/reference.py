"""References the MPC tracks: a fixed goal, or a quadrotor figure-eight."""
from __future__ import annotations

import numpy as np


class ConstantReference:
    """The same goal state at every time."""

    def __init__(self, x_goal):
        self.x_goal = np.asarray(x_goal, dtype=np.float64)

    def sample(self, t0: float, dt: float, count: int) -> np.ndarray:
        """Reference states at t0, t0 + dt, ... -> [count, n]."""
        return np.tile(self.x_goal, (count, 1))


class FigureEight:
    """A lemniscate of Gerono in the horizontal plane, for the quadrotor (12 states).

    p(t) = c + [a sin(w t), (b / 2) sin(2 w t), 0],  w = 2 pi / period,
    with matching world-frame velocities; attitude and rates reference zero.
    """

    def __init__(self, center=(0.0, 0.0, 0.5), a: float = 0.5, b: float = 0.5, period: float = 8.0):
        if period <= 0:
            raise ValueError(f"period must be > 0, got {period}")
        self.center = np.asarray(center, dtype=np.float64)
        self.a, self.b, self.w = float(a), float(b), 2 * np.pi / float(period)

    def sample(self, t0: float, dt: float, count: int) -> np.ndarray:
        t = t0 + dt * np.arange(count)
        X = np.zeros((count, 12))
        X[:, 0] = self.center[0] + self.a * np.sin(self.w * t)
        X[:, 1] = self.center[1] + 0.5 * self.b * np.sin(2 * self.w * t)
        X[:, 2] = self.center[2]
        X[:, 3] = self.a * self.w * np.cos(self.w * t)
        X[:, 4] = self.b * self.w * np.cos(2 * self.w * t)
        return X
