"""``FiniteDifferenceModel``: Jacobians of any black-box step by finite differences."""
from __future__ import annotations

import numpy as np

from .base import DynamicsModel, InputError

# How a finite-difference provider (``fd`` here, ``mujoco`` in sim_bridge) differentiates a step:
# centred differences cost 2 steps per column, forward ones 1 (plus one nominal step per time step)
# for a truncation error of O(eps) instead of O(eps^2); at eps = 1e-6 both are far below what an
# iLQR step can resolve (BENCHMARKS.md, "Forward differences and chord steps").
FD_SCHEMES = ("centered", "forward")


def check_fd_scheme(scheme) -> bool:
    """``scheme`` in ``FD_SCHEMES`` -> True for centred differences; anything else is refused."""
    if scheme not in FD_SCHEMES:
        raise InputError(f"fd_scheme must be one of {', '.join(FD_SCHEMES)}, got {scheme!r}")
    return scheme == "centered"


class FiniteDifferenceModel(DynamicsModel):
    """Wraps ``step_fn(x [n], u [m]) -> x' [n]``; 2 (n + m) calls per time step centred,
    n + m + 1 forward.

    ``eps`` is the relative perturbation; each coordinate is perturbed by
    ``eps * max(1, |value|)``, the usual balance of truncation and round-off.
    """

    def __init__(self, step_fn, n: int, m: int, dt: float, eps: float = 1e-6, centered: bool = True):
        self._step = step_fn
        self.n, self.m, self.dt, self.eps = n, m, float(dt), float(eps)
        self.centered = bool(centered)

    def step(self, x, u):
        return np.asarray(self._step(x, u), dtype=np.float64)

    def _column(self, f, v, j, f0):
        """d f / d v_j at v; f0 = f(v), which forward differences take as the other point."""
        h = self.eps * max(1.0, abs(v[j]))
        vp = v.copy()
        vp[j] += h
        if not self.centered:
            return (f(vp) - f0) / h
        vm = v.copy()
        vm[j] -= h
        return (f(vp) - f(vm)) / (2 * h)

    def linearize(self, X, U):
        N, n, m = U.shape[0], self.n, self.m
        A = np.empty((N, n, n))
        B = np.empty((N, n, m))
        for t in range(N):
            x, u = np.array(X[t], dtype=np.float64), np.array(U[t], dtype=np.float64)
            f0 = None if self.centered else self._step(x, u)
            for j in range(n):
                A[t, :, j] = self._column(lambda xx: self._step(xx, u), x, j, f0)
            for j in range(m):
                B[t, :, j] = self._column(lambda uu: self._step(x, uu), u, j, f0)
        return A, B
