"""The Riccati backward pass of iLQR, full or partial, in numba.

Notation as in the paper (Section III.B): the cost-to-go at step t is
``V_t(x) ~ s_t^T dx + 1/2 dx^T S_t dx``; the action-value expansion has
``Qx, Qu, Qxx, Quu, Qux``; gains are ``k = -Quu^-1 Qu``, ``K = -Quu^-1 Qux``.

Control limits use the clamped-direction rule of box-DDP (Tassa et al.,
2014): an input already at a bound whose step would push it further out is
held (its rows of k and K are zero), and the free inputs are re-solved.
Levenberg-Marquardt regularization adds ``mu I`` to ``Quu`` for the gains.
"""
from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def _cholesky_solve(H, G, out, L, y):
    """out = H^-1 G for a small SPD H [m, m], G [m, c]; False if H is not positive definite.

    Scratch (no allocation per step): L [m, m], y [m]. The diagonal of L holds the
    reciprocals of the factor's pivots, so the solves multiply instead of divide.
    """
    m = H.shape[0]
    for i in range(m):
        for j in range(i + 1):
            acc = H[i, j]
            for q in range(j):
                acc -= L[i, q] * L[j, q]
            if i == j:
                if not acc > 1e-12:  # also catches NaN
                    return False
                L[i, i] = 1.0 / np.sqrt(acc)
            else:
                L[i, j] = acc * L[j, j]
    c = G.shape[1]
    for col in range(c):
        for i in range(m):
            acc = G[i, col]
            for q in range(i):
                acc -= L[i, q] * y[q]
            y[i] = acc * L[i, i]
        for i in range(m - 1, -1, -1):
            acc = y[i]
            for q in range(i + 1, m):
                acc -= L[q, i] * out[q, col]
            out[i, col] = acc * L[i, i]
    return True


@nb.njit(cache=True)
def _quad_expansion(At, Bt, S, s, Q, R, dx, du, SA, Qx, Qu, Qxx, Quu, Qux):
    """Qx, Qu, Qxx, Quu, Qux at one step (paper eq. 10), with explicit loops.

    The loops keep the innermost index contiguous so LLVM vectorizes them,
    and skip zero entries of A and B (the model Jacobians are sparse).
    """
    n, m = At.shape[0], Bt.shape[1]
    # SA = S A = (A^T S)^T as S is symmetric; rows of A^T S only need A's non-zeros.
    SAt = Qxx  # scratch: Qxx is overwritten below
    SAt[:, :] = 0.0
    for q in range(n):
        for i in range(n):
            a = At[q, i]
            if a != 0.0:
                for j in range(n):
                    SAt[i, j] += a * S[q, j]
    for i in range(n):
        for j in range(n):
            SA[i, j] = SAt[j, i]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Q[i, j] * dx[j]
            Qxx[i, j] = Q[i, j]
        Qx[i] = acc
    for q in range(n):
        sq = s[q]
        for i in range(n):
            a = At[q, i]
            if a != 0.0:
                Qx[i] += a * sq
                for j in range(n):
                    Qxx[i, j] += a * SA[q, j]
    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += R[i, j] * du[j]
            Quu[i, j] = R[i, j]
        Qu[i] = acc
        for j in range(n):
            Qux[i, j] = 0.0
    for q in range(n):
        sq = s[q]
        for i in range(m):
            b = Bt[q, i]
            if b != 0.0:
                Qu[i] += b * sq
                for j in range(n):
                    Qux[i, j] += b * SA[q, j]
    # Quu += B^T S B, from SB = S B computed column by column.
    for j in range(m):
        for q in range(n):
            acc = 0.0
            for r in range(n):
                acc += S[q, r] * Bt[r, j]
            if acc != 0.0:
                for i in range(m):
                    Quu[i, j] += Bt[q, i] * acc


@nb.njit(cache=True)
def backward_pass(A, B, X, U, Xref, Uref, Q, R, Qf, u_min, u_max, mu, t_stop, k, K, s, S):
    """Run the recursion from t = T-1 down to ``t_stop`` (0 for a full pass).

    A [T, n, n], B [T, n, m] (only rows >= t_stop are read), X [T+1, n],
    U [T, m], Xref [T+1, n], Uref [T, m]. Writes k [T, m], K [T, m, n] for
    those rows and the value function at ``t_stop`` into s [n], S [n, n].
    Returns (ok, dV1, dV2): ok is False when Quu + mu I is not positive
    definite; the expected cost change of a step alpha is alpha dV1 + alpha^2 dV2.
    """
    T, m = U.shape
    n = X.shape[1]
    dx = np.empty(n)
    du = np.empty(m)
    for i in range(n):
        dx[i] = X[T, i] - Xref[T, i]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Qf[i, j] * dx[j]
            S[i, j] = Qf[i, j]
        s[i] = acc
    SA = np.empty((n, n))
    Qx = np.empty(n)
    Qu = np.empty(m)
    Qxx = np.empty((n, n))
    Quu = np.empty((m, m))
    Qux = np.empty((m, n))
    M = np.empty((m, n))
    H = np.empty((m, m))
    G = np.empty((m, 1 + n))
    sol = np.empty((m, 1 + n))
    free = np.empty(m, dtype=np.bool_)
    L = np.empty((m, m))
    y = np.empty(m)
    dV1 = 0.0
    dV2 = 0.0
    for t in range(T - 1, t_stop - 1, -1):
        for i in range(n):
            dx[i] = X[t, i] - Xref[t, i]
        for i in range(m):
            du[i] = U[t, i] - Uref[t, i]
        _quad_expansion(A[t], B[t], S, s, Q, R, dx, du, SA, Qx, Qu, Qxx, Quu, Qux)
        for i in range(m):
            for j in range(m):
                H[i, j] = Quu[i, j]
            H[i, i] += mu
            G[i, 0] = Qu[i]
            for j in range(n):
                G[i, 1 + j] = Qux[i, j]
        if not _cholesky_solve(H, G, sol, L, y):
            return False, 0.0, 0.0
        # Hold inputs that sit on a bound and would be pushed past it.
        any_clamped = False
        for i in range(m):
            ki = -sol[i, 0]
            clamped = (U[t, i] <= u_min[i] + 1e-9 and ki < 0.0) or (U[t, i] >= u_max[i] - 1e-9 and ki > 0.0)
            free[i] = not clamped
            any_clamped = any_clamped or clamped
        if any_clamped:
            for i in range(m):
                for j in range(m):
                    if free[i] and free[j]:
                        H[i, j] = Quu[i, j] + (mu if i == j else 0.0)
                    else:
                        H[i, j] = 1.0 if i == j else 0.0
                if not free[i]:
                    for j in range(1 + n):
                        G[i, j] = 0.0
            if not _cholesky_solve(H, G, sol, L, y):
                return False, 0.0, 0.0
        kt, Kt = k[t], K[t]
        for i in range(m):
            kt[i] = -sol[i, 0]
            for j in range(n):
                Kt[i, j] = -sol[i, 1 + j]
        # Value update (paper eq. 14), written for any k, K (clamped or not):
        # S = Qxx + K^T (Quu K + Qux) + Qux^T K,  s = Qx + K^T (Quu k + Qu) + Qux^T k.
        for i in range(m):
            for j in range(n):
                acc = Qux[i, j]
                for q in range(m):
                    acc += Quu[i, q] * Kt[q, j]
                M[i, j] = acc
        for i in range(n):
            acc = Qx[i]
            for l in range(m):
                Quu_k = Qu[l]
                for q in range(m):
                    Quu_k += Quu[l, q] * kt[q]
                acc += Kt[l, i] * Quu_k + Qux[l, i] * kt[l]
            s[i] = acc
        for i in range(n):
            for j in range(n):
                S[i, j] = Qxx[i, j]
        for l in range(m):
            for i in range(n):
                a = Kt[l, i]
                b = Qux[l, i]
                for j in range(n):
                    S[i, j] += a * M[l, j] + b * Kt[l, j]
        for i in range(n):
            for j in range(i + 1, n):
                v = 0.5 * (S[i, j] + S[j, i])
                S[i, j] = v
                S[j, i] = v
        for i in range(m):
            dV1 += kt[i] * Qu[i]
            acc = 0.0
            for q in range(m):
                acc += Quu[i, q] * kt[q]
            dV2 += 0.5 * kt[i] * acc
    return True, dV1, dV2


@nb.njit(cache=True)
def trajectory_cost(X, U, Xref, Uref, Q, R, Qf):
    """J = sum_t 1/2 dx^T Q dx + 1/2 du^T R du + 1/2 dx_T^T Qf dx_T; NaN counts as +inf."""
    T, m = U.shape
    n = X.shape[1]
    J = 0.0
    for t in range(T + 1):
        W = Qf if t == T else Q
        for i in range(n):
            di = X[t, i] - Xref[t, i]
            for j in range(n):
                J += 0.5 * di * W[i, j] * (X[t, j] - Xref[t, j])
        if t < T:
            for i in range(m):
                di = U[t, i] - Uref[t, i]
                for j in range(m):
                    J += 0.5 * di * R[i, j] * (U[t, j] - Uref[t, j])
    if not np.isfinite(J):
        return np.inf
    return J
