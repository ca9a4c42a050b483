"""The Riccati backward pass of iLQR, full or partial, in numba.

Notation as in the paper (Section III.B): the cost-to-go at step t is
``V_t(x) ~ s_t^T dx + 1/2 dx^T S_t dx``; the action-value expansion has
``Qx, Qu, Qxx, Quu, Qux``; gains are ``k = -Quu^-1 Qu``, ``K = -Quu^-1 Qux``.

Control limits as in box-DDP (Tassa et al., 2014): the feedforward step k_t
solves the box QP  min 1/2 k^T (Quu + mu I) k + Qu^T k  s.t.  u_min <= u_t + k <= u_max
(``box_qp``); an input that ends on a bound with the QP's gradient pointing
outward is held (its row of K is zero), and the free inputs get
``K_f = -(Quu + mu I)_ff^-1 Qux_f``. Deciding the held set from the sign of the
unconstrained step instead is not enough with coupled inputs: two rotors on
their limit can both look pushed outward while one of them would lower the cost
by leaving it, and iLQR then stops on that non-optimal point.
Levenberg-Marquardt regularization adds ``mu I`` to ``Quu`` for the gains.
"""
from __future__ import annotations

import numba as nb
import numpy as np

# An input within this of a bound counts as on it (inputs are O(1..10) in SI units).
BOUND_TOL = 1e-9
# Projected Newton on a handful of inputs settles in a few iterations; the caps only guard degenerate cases.
QP_MAX_ITERATIONS = 50
QP_MAX_HALVINGS = 40


@nb.njit(cache=True)
def _cholesky(H, L):
    """L = the Cholesky factor of a small SPD H [m, m]; False if H is not positive definite.

    The diagonal of L holds the reciprocals of the factor's pivots, so the solves multiply
    instead of divide.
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
    return True


@nb.njit(cache=True)
def _cholesky_solve(L, G, out, y):
    """out = H^-1 G for G [m, c], with L from ``_cholesky(H, L)``; scratch y [m].

    ``out`` may be ``G`` itself: each column is read whole before it is written.
    """
    m = L.shape[0]
    for col in range(G.shape[1]):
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


@nb.njit(cache=True)
def _masked(H, free, Hm):
    """Hm = H on the free rows and columns, the identity elsewhere (held inputs solve to 0)."""
    m = H.shape[0]
    for i in range(m):
        for j in range(m):
            if free[i] and free[j]:
                Hm[i, j] = H[i, j]
            else:
                Hm[i, j] = 1.0 if i == j else 0.0


@nb.njit(cache=True)
def _qp_value(H, g, x):
    """1/2 x^T H x + g^T x for a symmetric H."""
    v = 0.0
    for i in range(x.shape[0]):
        acc = 0.5 * H[i, i] * x[i] + g[i]
        for j in range(i):
            acc += H[i, j] * x[j]
        v += acc * x[i]
    return v


@nb.njit(cache=True)
def box_qp(H, g, lo, hi, x, free, L, Hm, d, grad, xn, y):
    """x = argmin 1/2 x^T H x + g^T x  s.t.  lo <= x <= hi (lo <= hi), for a small SPD H [m, m].

    Projected Newton (Bertsekas, 1982) from the feasible point nearest 0: hold the inputs on
    a bound whose gradient points outward, take the Newton step of the others; if it leaves
    the box, project it onto the box and halve it until the value drops enough (Armijo). The
    answer is exact once a Newton step inside the box leaves the held set as it was: the free
    gradient is then zero and every held input's gradient points outward (the QP's KKT
    conditions).

    On return ``free[i]`` is False for the inputs held on a bound at x, and L is the Cholesky
    factor of ``_masked(H, free)`` (for the feedback gains). Scratch: Hm [m, m], d [m, 1],
    grad, xn, y [m]. Returns False if H is not positive definite on the free inputs.
    """
    m = H.shape[0]
    for i in range(m):
        x[i] = min(max(0.0, lo[i]), hi[i])
        free[i] = True
    exact = False     # the last step was a full Newton step inside the box
    factored = False  # L factors H on the current free set
    for _ in range(QP_MAX_ITERATIONS):
        changed = False
        any_free = False
        all_free = True
        for i in range(m):
            gi = g[i]
            for j in range(m):
                gi += H[i, j] * x[j]
            grad[i] = gi
            held = (x[i] <= lo[i] + BOUND_TOL and gi > 0.0) or (x[i] >= hi[i] - BOUND_TOL and gi < 0.0)
            changed = changed or held == free[i]
            free[i] = not held
            any_free = any_free or not held
            all_free = all_free and not held
        if changed:
            factored = False
        if (exact and not changed) or not any_free:
            break
        if not factored:
            _masked(H, free, Hm)
            if not _cholesky(Hm, L):
                return False
            factored = True
        for i in range(m):
            d[i, 0] = -grad[i] if free[i] else 0.0
        _cholesky_solve(L, d, d, y)
        inside = True
        for i in range(m):
            v = x[i] + d[i, 0]
            inside = inside and lo[i] <= v <= hi[i]
        if inside:
            # The Newton step of a quadratic is exact on the free inputs: no line search. With
            # nothing held (the usual case, no bound in reach) that is the answer.
            for i in range(m):
                x[i] += d[i, 0]
            if all_free:
                break
            exact = True
            continue
        f0 = _qp_value(H, g, x)
        step = 1.0
        accepted = False
        for _ in range(QP_MAX_HALVINGS):
            slope = 0.0
            for i in range(m):
                xn[i] = min(max(x[i] + step * d[i, 0], lo[i]), hi[i])
                slope += grad[i] * (xn[i] - x[i])
            if _qp_value(H, g, xn) - f0 <= 0.1 * slope:
                accepted = True
                break
            step *= 0.5
        moved = False
        for i in range(m):
            moved = moved or xn[i] != x[i]
            x[i] = xn[i] if accepted else x[i]
        if not (accepted and moved):
            break  # no step lowers the value at rounding precision: x is the optimum
        exact = False
    if not factored:
        _masked(H, free, Hm)
        if not _cholesky(Hm, L):
            return False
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
def _add_terms(g, G, v, M):
    """v += g, M += G: a step's further cost terms into the expansion."""
    n = v.shape[0]
    for i in range(n):
        v[i] += g[i]
        for j in range(n):
            M[i, j] += G[i, j]


@nb.njit(cache=True)
def backward_pass(A, B, X, U, Xref, Uref, Q, R, Qf, u_min, u_max, mu, t_stop, k, K, s, S, Gx=None, Gxx=None):
    """Run the recursion from t = T-1 down to ``t_stop`` (0 for a full pass).

    A [T, n, n], B [T, n, m] (only rows >= t_stop are read), X [T+1, n],
    U [T, m], Xref [T+1, n], Uref [T, m]. Writes k [T, m], K [T, m, n] for
    those rows and the value function at ``t_stop`` into s [n], S [n, n].
    ``Gx [T+1, n]``, ``Gxx [T+1, n, n]`` (optional): gradient and (Gauss-Newton) Hessian of
    further state costs at each step of X, added to the quadratic cost's (residuals on sensors).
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
    if Gx is not None:
        _add_terms(Gx[T], Gxx[T], s, S)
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
    lo = np.empty(m)
    hi = np.empty(m)
    free = np.empty(m, dtype=np.bool_)
    L = np.empty((m, m))
    Hm = np.empty((m, m))
    d = np.empty((m, 1))
    grad = np.empty(m)
    xn = np.empty(m)
    y = np.empty(m)
    dV1 = 0.0
    dV2 = 0.0
    for t in range(T - 1, t_stop - 1, -1):
        for i in range(n):
            dx[i] = X[t, i] - Xref[t, i]
        for i in range(m):
            du[i] = U[t, i] - Uref[t, i]
        _quad_expansion(A[t], B[t], S, s, Q, R, dx, du, SA, Qx, Qu, Qxx, Quu, Qux)
        if Gx is not None:
            _add_terms(Gx[t], Gxx[t], Qx, Qxx)
        for i in range(m):
            for j in range(m):
                H[i, j] = Quu[i, j]
            H[i, i] += mu
            lo[i] = u_min[i] - U[t, i]
            hi[i] = u_max[i] - U[t, i]
            G[i, 0] = Qu[i]
            for j in range(n):
                G[i, 1 + j] = Qux[i, j]
        if not _cholesky(H, L):
            return False, 0.0, 0.0
        _cholesky_solve(L, G, sol, y)
        kt, Kt = k[t], K[t]
        inside = True
        for i in range(m):
            inside = inside and lo[i] <= -sol[i, 0] <= hi[i]
        if not inside:
            # The unconstrained step leaves the box (an inside one is the box QP's answer too).
            if not box_qp(H, Qu, lo, hi, kt, free, L, Hm, d, grad, xn, y):
                return False, 0.0, 0.0
            for i in range(m):
                for j in range(1 + n):
                    G[i, j] = G[i, j] if free[i] else 0.0
            _cholesky_solve(L, G, sol, y)
        for i in range(m):
            if inside:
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
