"""``AnalyticModel``: a system's own dynamics and exact Jacobians, compiled with numba."""
from __future__ import annotations

import numpy as np

from . import integrators as ig
from .base import DynamicsModel
from .kernels import SYSTEM_IDS, continuous


class AnalyticModel(DynamicsModel):
    """Discrete model of the compiled system ``name`` (see ``kernels``) with parameters ``params``."""

    def __init__(self, name: str, params: np.ndarray, n: int, m: int, dt: float, integrator: str = "rk4"):
        if integrator not in ig.METHODS:
            raise ValueError(f"integrator must be one of {sorted(ig.METHODS)}, got {integrator!r}")
        self.name, self.sid = name, SYSTEM_IDS[name]
        self.p = np.ascontiguousarray(params, dtype=np.float64)
        self.n, self.m, self.dt = n, m, float(dt)
        self.integrator = integrator
        self._method = ig.METHODS[integrator]
        self._rows, self._cols = ig.structure(self.sid, n, m, self.p)

    def step(self, x, u):
        out = np.empty(self.n)
        ig.step(self.sid, self._method, np.ascontiguousarray(x, dtype=np.float64),
                np.ascontiguousarray(u, dtype=np.float64), self.p, self.dt, out)
        return out

    def linearize(self, X, U):
        N = U.shape[0]
        A = np.empty((N, self.n, self.n))
        B = np.empty((N, self.n, self.m))
        ig.linearize(self.sid, self._method, np.ascontiguousarray(X[:N]), np.ascontiguousarray(U),
                     self.p, self.dt, self._rows, self._cols, A, B)
        return A, B

    def rollout(self, x0, U):
        X = np.empty((U.shape[0] + 1, self.n))
        ig.rollout(self.sid, self._method, np.ascontiguousarray(x0, dtype=np.float64), np.ascontiguousarray(U),
                   self.p, self.dt, X)
        return X

    def rollout_feedback(self, Xbar, Ubar, k, K, alpha, u_min, u_max):
        X = np.empty_like(Xbar)
        U = np.empty_like(Ubar)
        ig.rollout_feedback(self.sid, self._method, Xbar, Ubar, k, K, float(alpha), u_min, u_max,
                            self.p, self.dt, X, U)
        return X, U

    def continuous(self, x, u):
        """xdot = f(x, u), for tests and plotting."""
        out = np.empty(self.n)
        continuous(self.sid, np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64), self.p, out)
        return out
