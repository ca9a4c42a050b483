"""``FiniteDifferenceModel``: Jacobians of any black-box step by central differences."""
from __future__ import annotations

import numpy as np

from .base import DynamicsModel


class FiniteDifferenceModel(DynamicsModel):
    """Wraps ``step_fn(x [n], u [m]) -> x' [n]``; 2 (n + m) calls per Jacobian.

    ``eps`` is the relative perturbation; each coordinate is perturbed by
    ``eps * max(1, |value|)``, the usual balance of truncation and round-off.
    """

    def __init__(self, step_fn, n: int, m: int, dt: float, eps: float = 1e-6):
        self._step = step_fn
        self.n, self.m, self.dt, self.eps = n, m, float(dt), float(eps)

    def step(self, x, u):
        return np.asarray(self._step(x, u), dtype=np.float64)

    def linearize(self, X, U):
        N, n, m = U.shape[0], self.n, self.m
        A = np.empty((N, n, n))
        B = np.empty((N, n, m))
        for t in range(N):
            x, u = np.array(X[t], dtype=np.float64), np.array(U[t], dtype=np.float64)
            for j in range(n):
                h = self.eps * max(1.0, abs(x[j]))
                xp, xm = x.copy(), x.copy()
                xp[j] += h
                xm[j] -= h
                A[t, :, j] = (self._step(xp, u) - self._step(xm, u)) / (2 * h)
            for j in range(m):
                h = self.eps * max(1.0, abs(u[j]))
                up, um = u.copy(), u.copy()
                up[j] += h
                um[j] -= h
                B[t, :, j] = (self._step(x, up) - self._step(x, um)) / (2 * h)
        return A, B
