"""The MPC problem as a multiple-shooting NLP in CasADi, solved by IPOPT or Fatrop.

Decision vector in stage order w = [x_0, u_0, x_1, u_1, ..., x_{T-1}, u_{T-1}, x_T] (the
order Fatrop's structure detection needs), parameters p = [x0, r_0 .. r_T]:

    min  our cost J        s.t.  x_0 = x0,  x_{t+1} = F(x_t, u_t),  u_min <= u_t <= u_max,

F one classic RK4 step of dt on the continuous dynamics below, as our analytic model
does. CasADi needs the dynamics as its own symbolic expressions; ``ode`` restates our
systems' equations (``systems.cartpole``, ``systems.quadrotor``) with the same parameter
vector, and test/peers checks it against ``AnalyticModel.continuous``.

Warm start: the previous primal solution and multipliers shifted by the elapsed steps;
IPOPT with ``warm_start_init_point`` (its documented way to use them).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .problem import OCP, PeerController, shift_stages


def ode(system_name: str, x, u, p):
    """xdot of our continuous dynamics as CasADi expressions (x, u: SX columns)."""
    if system_name == "cartpole":
        mc, mp, l, g = (p[i] for i in range(4))
        M = mc + mp
        s, c = ca.sin(x[2]), ca.cos(x[2])
        temp = (u[0] + mp * l * x[3] ** 2 * s) / M
        thdd = (g * s - c * temp) / (l * (4.0 / 3.0 - mp * c * c / M))
        return ca.vertcat(x[1], temp - mp * l * thdd * c / M, x[3], thdd)
    if system_name == "quadrotor":
        mass, Ix, Iy, Iz, g = (p[i] for i in range(5))
        phi, th, psi = x[6], x[7], x[8]
        w1, w2, w3 = x[9], x[10], x[11]
        sphi, cphi, sth, cth, spsi, cpsi = ca.sin(phi), ca.cos(phi), ca.sin(th), ca.cos(th), ca.sin(psi), ca.cos(psi)
        a = (u[0] + u[1] + u[2] + u[3]) / mass
        tx = sum(p[9 + i] * u[i] for i in range(4))
        ty = -sum(p[5 + i] * u[i] for i in range(4))
        tz = sum(p[13 + i] * u[i] for i in range(4))
        return ca.vertcat(
            x[3], x[4], x[5],
            a * (cpsi * sth * cphi + spsi * sphi), a * (spsi * sth * cphi - cpsi * sphi), a * cth * cphi - g,
            w1 + sphi * sth / cth * w2 + cphi * sth / cth * w3, cphi * w2 - sphi * w3, (sphi * w2 + cphi * w3) / cth,
            (tx - (Iz - Iy) * w2 * w3) / Ix, (ty - (Ix - Iz) * w1 * w3) / Iy, (tz - (Iy - Ix) * w1 * w2) / Iz)
    raise ValueError(f"no CasADi dynamics for system {system_name!r}")


def rk4_step(system) -> ca.Function:
    """F(x, u) -> x' of one RK4 step of ``system.dt``, as our ``integrators.step``."""
    s_x, s_u = ca.SX.sym("x", system.n), ca.SX.sym("u", system.m)
    p, dt = [float(v) for v in system.params], system.dt

    def f(x):
        return ode(system.name, x, s_u, p)

    k1 = f(s_x)
    k2 = f(s_x + 0.5 * dt * k1)
    k3 = f(s_x + 0.5 * dt * k2)
    k4 = f(s_x + dt * k3)
    return ca.Function("F", [s_x, s_u], [s_x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)])


class CasadiNMPC(PeerController):
    """Multiple-shooting NMPC with ``solver`` in ``ipopt``, ``fatrop``; built once per OCP."""

    def __init__(self, ocp: OCP, solver: str = "ipopt", tol: float = 1e-8, max_iter: int = 100, jit: bool = False):
        super().__init__(ocp)
        s, T, c = ocp.system, ocp.horizon, ocp.cost
        n, m = s.n, s.m
        self.name = f"casadi-{solver}"
        self.n, self.m, self.T = n, m, T
        F = rk4_step(s)
        stages = [(ca.SX.sym(f"x{t}", n), ca.SX.sym(f"u{t}", m)) for t in range(T)]
        xT = ca.SX.sym("xT", n)
        x0 = ca.SX.sym("x0", n)
        ref = ca.SX.sym("ref", (T + 1) * n)
        r = [ref[t * n:(t + 1) * n] for t in range(T + 1)]
        J, g = 0, [stages[0][0] - x0]
        for t, (x, u) in enumerate(stages):
            du = u - s.u_goal
            J += 0.5 * ca.bilin(c.Q, x - r[t], x - r[t]) + 0.5 * ca.bilin(c.R, du, du)
            x_next = stages[t + 1][0] if t + 1 < T else xT
            g.append(x_next - F(x, u))
        J += 0.5 * ca.bilin(c.Qf, xT - r[T], xT - r[T])
        w = ca.vertcat(*[ca.vertcat(x, u) for x, u in stages], xT)
        nlp = {"x": w, "p": ca.vertcat(x0, ref), "f": J, "g": ca.vertcat(*g)}
        self.ng = (T + 1) * n
        if solver == "ipopt":
            opts = {"ipopt": {"print_level": 0, "tol": tol, "max_iter": max_iter, "warm_start_init_point": "yes",
                              "warm_start_bound_push": 1e-9, "warm_start_mult_bound_push": 1e-9,
                              "mu_init": 1e-3, "sb": "yes"},
                    "print_time": False}
        elif solver == "fatrop":
            opts = {"structure_detection": "auto", "equality": [True] * self.ng, "expand": True,
                    "fatrop": {"print_level": 0, "tol": tol, "max_iter": max_iter, "mu_init": 1e-3},
                    "print_time": False}
        else:
            raise ValueError(f"solver must be ipopt or fatrop, got {solver!r}")
        if jit:  # compile the generated C instead of running CasADi's virtual machine (the quadrotor's
            # derivatives took gcc -O1 more than 10 minutes here, so the bench runs without)
            opts.update(jit=True, compiler="shell", jit_options={"flags": ["-O1"], "verbose": False})
        self.solver = ca.nlpsol(f"mpc_{solver}", solver, nlp, opts)
        self.lbx = np.concatenate([np.concatenate([np.full(n, -np.inf), s.u_min]) for _ in range(T)]
                                  + [np.full(n, -np.inf)])
        self.ubx = np.concatenate([np.concatenate([np.full(n, np.inf), s.u_max]) for _ in range(T)]
                                  + [np.full(n, np.inf)])
        self._w = self._lam_x = self._lam_g = None

    def reset(self) -> None:
        super().reset()
        self._w = self._lam_x = self._lam_g = None

    def _stages(self, v, k):
        """Shift a stage-ordered vector (stage size n+m, then a last stage of size n) by k."""
        n, m, T = self.n, self.m, self.T
        body = shift_stages(v[:T * (n + m)].reshape(T, n + m), k)
        last = body[-1, :n] if k > 0 else v[T * (n + m):]
        return np.concatenate([body.ravel(), last])

    def _solve(self, x0, Xref, shift):
        n, m, T = self.n, self.m, self.T
        args = {"p": np.concatenate([x0, Xref.ravel()]), "lbx": self.lbx, "ubx": self.ubx,
                "lbg": np.zeros(self.ng), "ubg": np.zeros(self.ng)}
        if shift is None or self._w is None:
            U = self.ocp.Uref
            X = self.ocp.model.rollout(x0, U)
            args["x0"] = np.concatenate([np.hstack([X[:-1], U]).ravel(), X[-1]])
        else:
            args["x0"] = self._stages(self._w, shift)
            args["lam_x0"] = self._stages(self._lam_x, shift)
            args["lam_g0"] = shift_stages(self._lam_g.reshape(T + 1, n), shift).ravel()
        sol = self.solver(**args)
        stats = self.solver.stats()
        self._w = np.asarray(sol["x"]).ravel()
        self._lam_x, self._lam_g = np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel()
        U = self._w[:T * (n + m)].reshape(T, n + m)[:, n:]
        return U, float(sol["f"]), stats.get("iter_count", 0), bool(stats.get("success", False)), \
            {"status": stats.get("return_status", "")}
