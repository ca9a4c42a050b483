"""Discrete steps and their exact Jacobians for the compiled continuous models, in numba.

A continuous model is a pair of numba functions over a parameter vector ``p``,
reached through the table in ``kernels`` by a system id ``sid``:

    f(x [n], u [m], p, out [n])                 writes xdot
    jac(x [n], u [m], p, fx [n, n], fu [n, m])  writes df/dx, df/du

``jac`` writes every entry that can be non-zero, always the same ones; the
kernels hand it buffers zeroed once, so it need not clear them per call.

``method`` is 0 for explicit Euler and 1 for classic RK4; the RK4 Jacobian is
the chain rule through the four stages, so it is the exact derivative of the
discrete step, not of the continuous flow.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .kernels import continuous as f
from .kernels import continuous_jacobian as jac

EULER, RK4 = 0, 1
METHODS = {"euler": EULER, "rk4": RK4}


@nb.njit(cache=True)
def _matmul_sparse_left(Amat, Bmat, out):
    """out = Amat @ Bmat, skipping zero entries of Amat (model Jacobians are sparse)."""
    r, c = Amat.shape[0], Bmat.shape[1]
    out[:, :] = 0.0
    for i in range(r):
        for k in range(Amat.shape[1]):
            a = Amat[i, k]
            if a != 0.0:
                for j in range(c):
                    out[i, j] += a * Bmat[k, j]


@nb.njit(cache=True)
def _step(sid, method, x, u, p, h, out, w):
    """One step into ``out``; ``w`` [5, n] is scratch space (no allocation)."""
    n = x.shape[0]
    k1, k2, k3, k4, xs = w[0], w[1], w[2], w[3], w[4]
    f(sid, x, u, p, k1)
    if method == EULER:
        for i in range(n):
            out[i] = x[i] + h * k1[i]
        return
    for i in range(n):
        xs[i] = x[i] + 0.5 * h * k1[i]
    f(sid, xs, u, p, k2)
    for i in range(n):
        xs[i] = x[i] + 0.5 * h * k2[i]
    f(sid, xs, u, p, k3)
    for i in range(n):
        xs[i] = x[i] + h * k3[i]
    f(sid, xs, u, p, k4)
    for i in range(n):
        out[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@nb.njit(cache=True)
def step(sid, method, x, u, p, h, out):
    _step(sid, method, x, u, p, h, out, np.empty((5, x.shape[0])))


@nb.njit(cache=True)
def _step_jacobian(sid, method, x, u, p, h, A, B, wn, wnn, wnm):
    """A = d step / dx [n, n], B = d step / du [n, m] at (x, u).

    Scratch: wn [2, n], wnn [4, n, n], wnm [4, n, m]; wnn[0] and wnm[0] (fx, fu)
    must be zero on the first call (see the module docstring).
    """
    n, m = x.shape[0], u.shape[0]
    fx, dkx, sx, dxs = wnn[0], wnn[1], wnn[2], wnn[3]
    fu, dku, su, dus = wnm[0], wnm[1], wnm[2], wnm[3]
    k, xs = wn[0], wn[1]
    jac(sid, x, u, p, fx, fu)
    if method == EULER:
        for i in range(n):
            for j in range(n):
                A[i, j] = h * fx[i, j]
            A[i, i] += 1.0
            for j in range(m):
                B[i, j] = h * fu[i, j]
        return
    # Stage derivatives dk_s/dx, dk_s/du and the weighted sums that give A, B.
    dkx[:, :] = fx
    sx[:, :] = fx
    dku[:, :] = fu
    su[:, :] = fu
    f(sid, x, u, p, k)
    for s in range(3):
        c = 1.0 if s == 2 else 0.5
        w = 1.0 if s == 2 else 2.0
        for i in range(n):
            xs[i] = x[i] + c * h * k[i]
            for j in range(n):
                dxs[i, j] = c * h * dkx[i, j]
            dxs[i, i] += 1.0
            for j in range(m):
                dus[i, j] = c * h * dku[i, j]
        f(sid, xs, u, p, k)
        jac(sid, xs, u, p, fx, fu)
        _matmul_sparse_left(fx, dxs, dkx)
        _matmul_sparse_left(fx, dus, dku)
        for i in range(n):
            for j in range(n):
                sx[i, j] += w * dkx[i, j]
            for j in range(m):
                dku[i, j] += fu[i, j]
                su[i, j] += w * dku[i, j]
    for i in range(n):
        for j in range(n):
            A[i, j] = h / 6.0 * sx[i, j]
        A[i, i] += 1.0
        for j in range(m):
            B[i, j] = h / 6.0 * su[i, j]


@nb.njit(cache=True)
def linearize(sid, method, X, U, p, h, A, B):
    """Batched Jacobians: X [N, n], U [N, m] -> A [N, n, n], B [N, n, m]."""
    n, m = X.shape[1], U.shape[1]
    wn = np.empty((2, n))
    wnn = np.zeros((4, n, n))
    wnm = np.zeros((4, n, m))
    for t in range(U.shape[0]):
        _step_jacobian(sid, method, X[t], U[t], p, h, A[t], B[t], wn, wnn, wnm)


@nb.njit(cache=True)
def rollout(sid, method, x0, U, p, h, X):
    w = np.empty((5, x0.shape[0]))
    X[0] = x0
    for t in range(U.shape[0]):
        _step(sid, method, X[t], U[t], p, h, X[t + 1], w)


@nb.njit(cache=True)
def rollout_feedback(sid, method, Xbar, Ubar, k, K, alpha, u_min, u_max, p, h, X, U):
    """The forward pass: u_t = clip(Ubar_t + alpha k_t + K_t (x_t - Xbar_t))."""
    T, m = Ubar.shape
    n = Xbar.shape[1]
    w = np.empty((5, n))
    X[0] = Xbar[0]
    for t in range(T):
        for i in range(m):
            v = Ubar[t, i] + alpha * k[t, i]
            for j in range(n):
                v += K[t, i, j] * (X[t, j] - Xbar[t, j])
            U[t, i] = min(max(v, u_min[i]), u_max[i])
        _step(sid, method, X[t], U[t], p, h, X[t + 1], w)
