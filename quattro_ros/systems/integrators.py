"""Discrete steps and their exact Jacobians for the compiled continuous models, in numba.

A continuous model is a pair of numba functions over a parameter vector ``p``,
reached through the table in ``kernels`` by a system id ``sid``:

    f(x [n], u [m], p, out [n])                          writes xdot
    jac(x [n], u [m], p, out [n], fx [n, n], fu [n, m])  writes xdot, df/dx, df/du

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


_UNWRITTEN = -1.2345678901234567e300  # a value no model writes


@nb.njit(cache=True)
def structure(sid, n, m, p):
    """Rows and columns of the entries of df/dx that ``jac`` writes (its sparsity pattern).

    Found by filling J [n, n+m] with a sentinel and seeing what one call overwrites (at a
    generic point, so even a NaN written there counts), so a model needs no separate
    declaration of its pattern: by the contract above the written entries do not depend
    on the point.
    """
    x = 0.1 + 0.01 * np.arange(n)
    u = 0.1 + 0.01 * np.arange(m)
    J = np.full((n, n + m), _UNWRITTEN)
    jac(sid, x, u, p, np.empty(n), J[:, :n], J[:, n:])
    count = 0
    for i in range(n):
        for q in range(n):
            if J[i, q] != _UNWRITTEN:
                count += 1
    rows = np.empty(count, dtype=np.int64)
    cols = np.empty(count, dtype=np.int64)
    count = 0
    for i in range(n):
        for q in range(n):
            if J[i, q] != _UNWRITTEN:
                rows[count], cols[count] = i, q
                count += 1
    return rows, cols


@nb.njit(cache=True)
def _step_jacobian(sid, method, x, u, p, h, A, B, rows, cols, wn, fx, fu, D, Dn, S):
    """A = d step / dx [n, n], B = d step / du [n, m] at (x, u).

    RK4 as the chain rule on the stage derivatives D_s = d k_s / d(x, u) [n, n+m]:
    k_s = f(x + c_s h k_{s-1}, u) gives D_s = [fx_s | fu_s] + c_s h fx_s D_{s-1}, and
    [A | B] = [I | 0] + h/6 (D_1 + 2 D_2 + 2 D_3 + D_4). The product with fx_s only
    visits its structural non-zeros (rows, cols from ``structure``). Scratch: wn [2, n],
    fx [n, n] and fu [n, m] (zero outside the pattern), D, Dn, S [n, n+m].
    """
    n, m = x.shape[0], u.shape[0]
    k, xs = wn[0], wn[1]
    jac(sid, x, u, p, k, fx, fu)
    if method == EULER:
        for i in range(n):
            for j in range(n):
                A[i, j] = h * fx[i, j]
            A[i, i] += 1.0
            for j in range(m):
                B[i, j] = h * fu[i, j]
        return
    for i in range(n):
        for j in range(n):
            D[i, j] = S[i, j] = fx[i, j]
        for j in range(m):
            D[i, n + j] = S[i, n + j] = fu[i, j]
    for s in range(3):
        ch = h if s == 2 else 0.5 * h
        w = 1.0 if s == 2 else 2.0
        for i in range(n):
            xs[i] = x[i] + ch * k[i]
        jac(sid, xs, u, p, k, fx, fu)
        for i in range(n):
            for j in range(n):
                Dn[i, j] = fx[i, j]
            for j in range(m):
                Dn[i, n + j] = fu[i, j]
        for e in range(rows.shape[0]):
            i, q = rows[e], cols[e]
            a = ch * fx[i, q]
            for j in range(n + m):
                Dn[i, j] += a * D[q, j]
        for i in range(n):
            for j in range(n + m):
                S[i, j] += w * Dn[i, j]
        D, Dn = Dn, D
    for i in range(n):
        for j in range(n):
            A[i, j] = h / 6.0 * S[i, j]
        A[i, i] += 1.0
        for j in range(m):
            B[i, j] = h / 6.0 * S[i, n + j]


@nb.njit(cache=True)
def linearize(sid, method, X, U, p, h, rows, cols, A, B):
    """Batched Jacobians: X [N, n], U [N, m] -> A [N, n, n], B [N, n, m].

    rows, cols: the pattern of df/dx from ``structure``.
    """
    n, m = X.shape[1], U.shape[1]
    wn = np.empty((2, n))
    fx, fu = np.zeros((n, n)), np.zeros((n, m))
    W = np.empty((3, n, n + m))
    for t in range(U.shape[0]):
        _step_jacobian(sid, method, X[t], U[t], p, h, A[t], B[t], rows, cols, wn, fx, fu, W[0], W[1], W[2])


@nb.njit(cache=True)
def rollout(sid, method, x0, U, p, h, X):
    w = np.empty((5, x0.shape[0]))
    X[0] = x0
    for t in range(U.shape[0]):
        _step(sid, method, X[t], U[t], p, h, X[t + 1], w)


@nb.njit(cache=True)
def feedback_control(t, X, Xbar, Ubar, k, K, alpha, u_min, u_max, U):
    """The forward pass's control law at step t: U_t = clip(Ubar_t + alpha k_t + K_t (X_t - Xbar_t))."""
    for i in range(U.shape[1]):
        v = Ubar[t, i] + alpha * k[t, i]
        for j in range(X.shape[1]):
            v += K[t, i, j] * (X[t, j] - Xbar[t, j])
        U[t, i] = min(max(v, u_min[i]), u_max[i])


@nb.njit(cache=True)
def rollout_feedback(sid, method, Xbar, Ubar, k, K, alpha, u_min, u_max, p, h, X, U):
    """The forward pass: ``feedback_control`` then one step, for t = 0..T-1."""
    w = np.empty((5, Xbar.shape[1]))
    X[0] = Xbar[0]
    for t in range(Ubar.shape[0]):
        feedback_control(t, X, Xbar, Ubar, k, K, alpha, u_min, u_max, U)
        _step(sid, method, X[t], U[t], p, h, X[t + 1], w)
