"""The MPC problem as a sequence of quadratic programs: OSQP called directly, and CVXPY.

Linearizing our dynamics about a trajectory (X̄, Ū) (the rollout of the current
inputs) gives the QP over z = [x_0 .. x_T, u_0 .. u_{T-1}]:

    min  1/2 sum_t |x_t - r_t|^2_Q + 1/2 |u_t - u_ref|^2_R + 1/2 |x_T - r_T|^2_Qf
    s.t. x_0 = x0,  x_{t+1} = A_t x_t + B_t u_t + c_t,  u_min <= u_t <= u_max,

with A_t, B_t our analytic Jacobians of the RK4 step and c_t = f(x̄_t, ū_t) - A_t x̄_t - B_t ū_t.
The cost is our cost exactly (it is already quadratic); only the dynamics are linearized.

``SQPController`` runs sequential quadratic programming per control period: solve the QP,
take a step toward its inputs with the same backtracking line search and the same stopping
test on the cost change as our iLQR (``SolverSettings``), relinearize, repeat. At the fixed
point the inputs satisfy the same first-order conditions as iLQR's (both are Gauss-Newton in
the dynamics), so both converge to the same optimum; one QP per period (``max_qp=1``) is the
real-time-iteration variant, which is cheaper and not converged.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..control.ilqr import evaluate
from ..control.settings import SolverSettings
from .problem import OCP, PeerController, shift_stages


def linearization(ocp: OCP, X: np.ndarray, U: np.ndarray):
    """A [T, n, n], B [T, n, m], c [T, n] of our dynamics about the rollout (X, U)."""
    A, B = ocp.model.linearize(X[:-1], U)
    c = X[1:] - np.einsum("tij,tj->ti", A, X[:-1]) - np.einsum("tij,tj->ti", B, U)
    return A, B, c


class OSQPDirect:
    """The QP in OSQP's own form (1/2 z'Pz + q'z, l <= Mz <= u), set up once, updated per solve.

    The sparsity pattern of M keeps every entry of every A_t and B_t (dense blocks), so
    a new linearization is one ``update(Ax=...)`` of the data vector. Warm start: the
    previous primal and dual solution shifted by the elapsed steps.
    """

    name = "osqp"

    def __init__(self, ocp: OCP, eps: float = 1e-5, max_iter: int = 20000):
        import osqp
        s, T = ocp.system, ocp.horizon
        n, m = s.n, s.m
        self.n, self.m, self.T = n, m, T
        self.nx, self.nz = (T + 1) * n, (T + 1) * n + T * m
        c = self.cost = ocp.cost
        self.P = sp.block_diag([sp.kron(sp.eye(T), c.Q), c.Qf, sp.kron(sp.eye(T), c.R)], format="csc")
        rows, cols, const = [], [], []
        # x_t identities of the initial condition and the dynamics rows.
        rows.append(np.arange(self.nx))
        cols.append(np.arange(self.nx))
        const.append(np.ones(self.nx))
        # Input box rows.
        rows.append(self.nx + np.arange(T * m))
        cols.append(self.nx + np.arange(T * m))
        const.append(np.ones(T * m))
        t, i, j = np.meshgrid(np.arange(T), np.arange(n), np.arange(n), indexing="ij")
        rows.append(((t + 1) * n + i).ravel())
        cols.append((t * n + j).ravel())
        t, i, j = np.meshgrid(np.arange(T), np.arange(n), np.arange(m), indexing="ij")
        rows.append(((t + 1) * n + i).ravel())
        cols.append((self.nx + t * m + j).ravel())
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        self._const = np.concatenate(const)
        # Numbering the entries 1..N and converting to CSC tells where each one lands in Ax.
        order = sp.coo_matrix((np.arange(1, rows.size + 1, dtype=float), (rows, cols)),
                              shape=(self.nx + T * m, self.nz)).tocsc()
        self._perm = order.data.astype(np.int64) - 1
        M = order.copy()
        M.data = self._values(np.zeros((T, n, n)), np.zeros((T, n, m)))
        self.u_box = (np.tile(s.u_min, T), np.tile(s.u_max, T))
        l, u = self._bounds(np.zeros(n), np.zeros((T, n)))
        self.solver = osqp.OSQP()
        self.solver.setup(sp.triu(self.P, format="csc"), np.zeros(self.nz), M, l, u, verbose=False,
                          eps_abs=eps, eps_rel=eps, max_iter=max_iter, warm_starting=True, polishing=False)
        self._z = self._y = None

    def _values(self, A, B):
        return np.concatenate([self._const, -A.reshape(-1), -B.reshape(-1)])[self._perm]

    def _bounds(self, x0, c):
        eq = np.concatenate([x0, c.reshape(-1)])
        return np.concatenate([eq, self.u_box[0]]), np.concatenate([eq, self.u_box[1]])

    def q(self, Xref, Uref):
        c = self.cost
        return -np.concatenate([(Xref[:-1] @ c.Q).reshape(-1), Xref[-1] @ c.Qf, (Uref @ c.R).reshape(-1)])

    def shift(self, steps: int) -> None:
        """Shift the kept solution by ``steps`` stages (the next warm start)."""
        if self._z is None or steps == 0:
            return
        n, m, T = self.n, self.m, self.T
        X = shift_stages(self._z[:self.nx].reshape(T + 1, n), steps)
        U = shift_stages(self._z[self.nx:].reshape(T, m), steps)
        yx = shift_stages(self._y[:self.nx].reshape(T + 1, n), steps)
        yu = shift_stages(self._y[self.nx:].reshape(T, m), steps)
        self._z = np.concatenate([X.ravel(), U.ravel()])
        self._y = np.concatenate([yx.ravel(), yu.ravel()])

    def forget(self) -> None:
        self._z = self._y = None

    def solve(self, x0, A, B, c, Xref, Uref):
        """Inputs U [T, m] of the QP, OSQP's iteration count and whether it solved."""
        l, u = self._bounds(x0, c)
        self.solver.update(q=self.q(Xref, Uref), l=l, u=u, Ax=self._values(A, B))
        if self._z is not None:
            self.solver.warm_start(x=self._z, y=self._y)
        res = self.solver.solve()
        ok = res.info.status_val in (1, 2)  # solved, solved inaccurate
        if ok:
            self._z, self._y = res.x, res.y
        return res.x[self.nx:].reshape(self.T, self.m), int(res.info.iter), ok


class CvxpyQP:
    """The same QP written in CVXPY as a parametrized (DPP) problem: compiled once, then each
    solve only substitutes the parameters (A_t, B_t, c_t, x0, the reference).

    ``solver`` is any CVXPY QP-capable solver name (OSQP, ECOS, SCS, CLARABEL); solvers that
    can warm-start (OSQP, SCS) get CVXPY's ``warm_start=True`` (its previous solution).
    """

    WARM = ("OSQP", "SCS")

    def __init__(self, ocp: OCP, solver: str, eps: float = 1e-5, max_iter: int = 20000):
        import cvxpy as cp
        s, T, c = ocp.system, ocp.horizon, ocp.cost
        n, m = s.n, s.m
        self.name = f"cvxpy-{solver.lower()}"
        self.solver = solver
        self.T, self.m = T, m
        self.x = cp.Variable((T + 1, n))
        self.u = cp.Variable((T, m))
        self.A = [cp.Parameter((n, n)) for _ in range(T)]
        self.B = [cp.Parameter((n, m)) for _ in range(T)]
        self.c = cp.Parameter((T, n))
        self.x0 = cp.Parameter(n)
        self.Xref = cp.Parameter((T + 1, n))
        self.Uref = cp.Parameter((T, m))
        Lq, Lf, Lr = (np.linalg.cholesky(W) for W in (c.Q, c.Qf, c.R))
        objective = 0.5 * (cp.sum_squares((self.x[:T] - self.Xref[:T]) @ Lq)
                           + cp.sum_squares((self.x[T] - self.Xref[T]) @ Lf)
                           + cp.sum_squares((self.u - self.Uref) @ Lr))
        cons = [self.x[0] == self.x0, self.u >= np.tile(s.u_min, (T, 1)), self.u <= np.tile(s.u_max, (T, 1))]
        cons += [self.x[t + 1] == self.A[t] @ self.x[t] + self.B[t] @ self.u[t] + self.c[t] for t in range(T)]
        self.problem = cp.Problem(cp.Minimize(objective), cons)
        if not self.problem.is_dpp():
            raise RuntimeError("the CVXPY problem is not DPP: every solve would recompile it")
        self.options = {"OSQP": {"eps_abs": eps, "eps_rel": eps, "max_iter": max_iter, "polish": False},
                        "SCS": {"eps_abs": eps, "eps_rel": eps},
                        "ECOS": {}, "CLARABEL": {}}[solver]

    def shift(self, steps: int) -> None:
        pass  # CVXPY's warm start is its own last solution; it offers no shifted one

    def forget(self) -> None:
        pass

    def solve(self, x0, A, B, c, Xref, Uref):
        import cvxpy as cp
        for t in range(self.T):
            self.A[t].value = A[t]
            self.B[t].value = B[t]
        self.c.value, self.x0.value, self.Xref.value, self.Uref.value = c, x0, Xref, Uref
        try:
            self.problem.solve(solver=self.solver, warm_start=self.solver in self.WARM, **self.options)
        except cp.error.SolverError:
            return None, 0, False
        ok = self.problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
        its = self.problem.solver_stats.num_iters or 0
        return (self.u.value if ok else None), int(its), ok


class SQPController(PeerController):
    """SQP per control period on a QP backend (``OSQPDirect`` or ``CvxpyQP``).

    Iteration: linearize about the rollout of the current inputs, solve the QP, line search
    u + alpha (u_qp - u) on our nonlinear cost (alphas and stopping test of ``settings``,
    the ones our iLQR uses), stop when the cost change passes ``settings.converged``,
    when no step lowers the cost, or after ``max_qp`` QPs.
    """

    def __init__(self, ocp: OCP, backend, settings: SolverSettings, max_qp: int | None = None):
        super().__init__(ocp)
        self.backend, self.settings = backend, settings
        self.max_qp = max_qp or settings.max_iterations
        self.name = backend.name + ("-rti" if self.max_qp == 1 else "")
        self._U = None

    def reset(self) -> None:
        super().reset()
        self._U = None
        self.backend.forget()

    def _solve(self, x0, Xref, shift):
        ocp, s = self.ocp, self.settings
        if shift is None or self._U is None:
            U = ocp.Uref.copy()
            self.backend.forget()
        else:
            U = shift_stages(self._U, shift)
            self.backend.shift(shift)
        Uref = ocp.Uref
        problem = ocp.problem(Xref)
        X = ocp.model.rollout(x0, U)
        J = evaluate(problem, X, U)
        qp_iters, converged, failed = 0, False, False
        for it in range(self.max_qp):
            A, B, c = linearization(ocp, X, U)
            Uqp, k, ok = self.backend.solve(x0, A, B, c, Xref, Uref)
            qp_iters += k
            if not ok:
                failed = True
                break
            accepted, best = False, np.inf
            for alpha in s.alphas:
                Un = np.clip(U + alpha * (Uqp - U), ocp.system.u_min, ocp.system.u_max)
                Xn = ocp.model.rollout(x0, Un)
                Jn = evaluate(problem, Xn, Un)
                if Jn < J:
                    accepted = True
                    break
                best = min(best, Jn)
            if not accepted:
                # No descent along the QP's step: converged if no trial moved the cost by more than
                # the stopping test allows, otherwise the QP's answer was too inexact to help.
                converged = s.converged(best - J, J)
                failed = not converged
                break
            dJ = J - Jn
            X, U, J = Xn, Un, Jn
            if s.converged(dJ, J):
                converged = True
                break
        self._U = U
        return U, J, it + 1, converged and not failed, {"qp_iterations": qp_iters, "qp_failed": failed}
