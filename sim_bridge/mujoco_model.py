"""``MujocoModel``: MuJoCo as a black-box ``DynamicsModel``, differentiated by finite differences.

This is the "expensive linearization" provider: ``step`` is ``mj_step`` on a private
copy of the shipped MJCF with ``opt.timestep = system.dt``, and ``linearize`` finite-
differences that step in MuJoCo's tangent space, then maps the Jacobians to our state
coordinates by the chain rule.

Tangent space and the chain rule
--------------------------------
MuJoCo perturbs a state ``s = (qpos, qvel)`` along ``ds = [dqpos (nv), dqvel (nv)]``;
for the quadrotor's free joint ``dqpos = [dp (world), d_rot]`` where ``d_rot`` is a
body-frame rotation vector (``q' = q * exp(d_rot / 2)``). With ``x`` our state and
``T(x) = d(tangent)/d(x)`` (a permutation, and for Euler angles ``d_rot = E(rpy) d_rpy``,
``w_body = E(rpy) rpy_dot``, see ``sim_bridge.state_maps``)::

    A_ours = T(x')^-1  A_tan  T(x),    B_ours = T(x')^-1  B_tan,

with ``x'`` the next state. The cart-pole's ``T`` is a permutation.

Which finite differences
------------------------
``mujoco.mjd_transitionFD`` refuses the RK4 integrator in MuJoCo >= 3.3 ("RK4 integrator
is not supported"), and both shipped MJCFs (and the analytic models we must agree with)
use RK4. So for RK4 this module runs the same centred differences itself, all
``N * (1 + 2 (2 nv + nu))`` perturbed one-step simulations of a horizon in one
``mujoco.rollout`` call (C, no Python per step), with ``mjd_transitionFD``'s conventions:
tangent-space perturbations (``mj_integratePos`` semantics), tangent-space output
differences (``mj_differentiatePos`` semantics) and one-sided differences for a control
at its ctrlrange limit. For the other integrators (``euler``, ``implicit``,
``implicitfast``) ``linearize`` calls ``mjd_transitionFD`` once per time step.

Commands outside the actuators' ctrlrange are clamped by MuJoCo, as in the plant; their
columns of ``B`` are then zero.
"""
from __future__ import annotations

import contextlib

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from quattro_ros.systems.base import DynamicsModel, InputError, System
from quattro_ros.systems.integrators import feedback_control
from quattro_ros.systems.rotations import quat_conj, quat_log, quat_mul

from . import compiled_rollout
from .chart import joint_layout
from .physics import ctrl_limits, model_and_map

INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
_STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
ROLLOUTS = ("compiled", "python")


class _TangentLayout:
    """Vectorised ``mj_integratePos`` / ``mj_differentiatePos`` for a model's joints.

    ``scalar_q`` / ``scalar_v``: qpos and tangent indices of slide, hinge and the
    position part of free joints (plain addition); ``quat_q [k]`` (start index of each
    quaternion in qpos) with ``quat_v [k]`` (start of its 3 tangent entries).
    """

    def __init__(self, model: mujoco.MjModel):
        self.scalar_q, self.scalar_v, self.quat_q, self.quat_v = joint_layout(model)

    def nudge(self, qpos: np.ndarray, plus: np.ndarray, minus, h: float) -> None:
        """Move ``qpos [N, K, nq]`` in place along every position tangent direction at once.

        Row ``plus[i]`` moves by ``+h`` along tangent direction ``i`` (``i < nv``), row
        ``minus[i]`` (if ``minus`` is not None) by ``-h``: ``mj_integratePos`` on each.
        """
        for rows, step in ((plus, h), (minus, -h)):
            if rows is None:
                continue
            qpos[:, rows[self.scalar_v], self.scalar_q] += step
            for qa, va in zip(self.quat_q, self.quat_v):
                dq = np.zeros((3, 4))
                dq[:, 0] = np.cos(0.5 * step)
                dq[[0, 1, 2], [1, 2, 3]] = np.sin(0.5 * step)
                r = rows[va:va + 3]
                qpos[:, r, qa:qa + 4] = quat_mul(qpos[:, r, qa:qa + 4], dq)

    def differentiate(self, qpos1: np.ndarray, qpos2: np.ndarray, out: np.ndarray, scale: float) -> None:
        """``out [..., nv] = (qpos2 - qpos1) * scale`` in the tangent space."""
        out[..., self.scalar_v] = (qpos2[..., self.scalar_q] - qpos1[..., self.scalar_q]) * scale
        for qa, va in zip(self.quat_q, self.quat_v):
            rel = quat_mul(quat_conj(qpos1[..., qa:qa + 4]), qpos2[..., qa:qa + 4])
            out[..., va:va + 3] = quat_log(rel) * scale


class MujocoModel(DynamicsModel):
    """Discrete model x' = f(x, u) = one MuJoCo step of length ``system.dt``.

    ``system``: a ``System`` (or its name). ``integrator``: ``rk4``, ``euler``,
    ``implicit``, ``implicitfast`` or None for the MJCF's own (RK4 in both shipped
    models). ``eps``: finite-difference step in tangent and control units.
    ``centered``: centred (default) or forward differences. ``nthread``: threads for
    the batched RK4 differences and for step sizes rolled out together (0 = the calling thread).
    ``rollouts``: ``compiled`` (default: the forward pass in C, ``sim_bridge.compiled_rollout``;
    the Python loop, with one warning, where it cannot be built) or ``python`` (the loop, always).
    ``mj_timers``: keep MuJoCo's profiling timers (``mjData.timer``, which the Python bindings switch
    on) running in rollouts and linearizations; by default they are paused there, which changes no
    result and removes most of ``mj_step``'s time (``compiled_rollout.paused_timers``).
    """

    def __init__(self, system: System | str, integrator: str | None = None, eps: float = 1e-6,
                 centered: bool = True, nthread: int = 0, rollouts: str = "compiled", mj_timers: bool = False):
        if isinstance(system, str):
            from quattro_ros.systems import get_system
            system = get_system(system)
        self.system = system
        self.model, self.map = model_and_map(system)   # our own copy: the plant's model is untouched
        self.model.opt.timestep = float(system.dt)
        if integrator is not None:
            key = str(integrator).lower()
            if key not in INTEGRATORS:
                raise InputError(f"integrator must be one of {', '.join(INTEGRATORS)} or None, got {integrator!r}")
            self.model.opt.integrator = INTEGRATORS[key]
        self.integrator = {v: k for k, v in INTEGRATORS.items()}[int(self.model.opt.integrator)]
        if self.model.nu != system.m:
            raise ValueError(f"{system.name} MJCF has {self.model.nu} actuators, the system has m={system.m}")
        if not (np.isfinite(eps) and eps > 0):
            raise InputError(f"eps must be a positive number, got {eps!r}")
        self.n, self.m, self.dt = system.n, system.m, float(system.dt)
        self.eps, self.centered = float(eps), bool(centered)
        if self.model.na:
            raise ValueError(f"{system.name} MJCF has actuator activations (na={self.model.na}); "
                             "MujocoModel's state map has no place for them")
        self.data = mujoco.MjData(self.model)
        self.u_min, self.u_max = ctrl_limits(self.model)
        self._limited = self.model.actuator_ctrllimited.astype(bool)
        nv = self.model.nv
        self.ndx = 2 * nv + self.model.na
        self._nq, self._nv = self.model.nq, nv
        self._nstate = mujoco.mj_stateSize(self.model, _STATE_SPEC)
        self._layout = _TangentLayout(self.model)
        # Per-time-step scratch for mjd_transitionFD (non-RK4 integrators).
        self._Atan1 = np.zeros((self.ndx, self.ndx))
        self._Btan1 = np.zeros((self.ndx, self.m))
        self._nthread = int(nthread)
        self._roller = mj_rollout.Rollout(nthread=self._nthread)
        self._datas = [self.data] + [mujoco.MjData(self.model) for _ in range(max(0, self._nthread - 1))]
        self._cache: dict = {}   # batch length -> preallocated batch buffers
        if rollouts not in ROLLOUTS:
            raise InputError(f"rollouts must be one of {', '.join(ROLLOUTS)}, got {rollouts!r}")
        self._compiled = None
        self.mj_timers = bool(mj_timers)
        self._pause = contextlib.nullcontext if self.mj_timers else compiled_rollout.paused_timers
        if rollouts == "compiled":
            self._compiled = compiled_rollout.for_model(self.model, self.map, self._datas,
                                                        pause_timers=not self.mj_timers)
        self.rollouts = "compiled" if self._compiled is not None else "python"
        # Step sizes control.ilqr.forward_pass asks for per call (rollout_feedback_many, on up to nthread
        # threads). 1: on the shared 2-core bench machine two per call on two threads made the quadrotor's
        # solves 2.9x slower (the second thread waits for a core), and serially an extra candidate is wasted
        # work in 94 % of its line searches (sim_bridge.compiled_rollout).
        self.rollout_batch = 1

    # ------------------------------------------------------------------------------------------
    # Stepping

    def step(self, x, u):
        x = np.asarray(x, dtype=np.float64)
        d = self.data
        self.map.to_mj(x, d.qpos, d.qvel)
        d.ctrl[:] = u
        mujoco.mj_step(self.model, d)
        return self.map.from_mj(d.qpos, d.qvel, np.empty(self.n), ref=x)

    def rollout(self, x0, U):
        """Open loop from ``x0 [n]`` under ``U [T, m]`` -> ``X [T+1, n]``, stepping MuJoCo continuously
        from ``mj_resetData`` and ``x0``."""
        if self._compiled is not None:
            return self._compiled.open_loop(x0, U)
        U = np.asarray(U, dtype=np.float64)
        X = np.empty((U.shape[0] + 1, self.n))
        X[0] = x0
        d, model, smap = self.data, self.model, self.map
        mujoco.mj_resetData(model, d)
        smap.to_mj(X[0], d.qpos, d.qvel)
        qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
        with self._pause():
            for t in range(U.shape[0]):
                ctrl[:] = U[t]
                mujoco.mj_step(model, d)
                smap.from_mj(qpos, qvel, X[t + 1], ref=X[t])
        return X

    def rollout_feedback(self, Xbar, Ubar, k, K, alpha, u_min, u_max):
        """iLQR forward pass: u_t = clip(Ubar_t + alpha k_t + K_t (x_t - Xbar_t)), x_{t+1} = f(x_t, u_t)."""
        if self._compiled is not None:
            X, U = self._compiled.feedback(Xbar, Ubar, k, K, (float(alpha),), u_min, u_max)
            return X[0], U[0]
        return self._python_rollout_feedback(Xbar, Ubar, k, K, alpha, u_min, u_max)

    def rollout_feedback_many(self, Xbar, Ubar, k, K, alphas, u_min, u_max):
        """``rollout_feedback`` for each step size of ``alphas``, in one call -> ``X [A, T+1, n]``,
        ``U [A, T, m]``; with ``nthread`` > 1 they run on that many threads (``forward_pass`` asks for
        ``rollout_batch`` at a time). Each rollout is the one ``rollout_feedback`` gives for its alpha,
        to the bit."""
        if self._compiled is not None:
            return self._compiled.feedback(Xbar, Ubar, k, K, alphas, u_min, u_max, nthread=max(1, self._nthread))
        runs = [self._python_rollout_feedback(Xbar, Ubar, k, K, a, u_min, u_max) for a in alphas]
        return np.stack([r[0] for r in runs]), np.stack([r[1] for r in runs])

    def _python_rollout_feedback(self, Xbar, Ubar, k, K, alpha, u_min, u_max):
        """The forward pass as a Python loop: the reference the compiled one matches on every step.

        Each rollout starts from ``mj_resetData`` (MuJoCo's warm start, time and any other carried state
        at their defaults) and ``Xbar[0]``, so it depends on its inputs only."""
        T = Ubar.shape[0]
        X = np.empty_like(Xbar, dtype=np.float64)
        U = np.empty_like(Ubar, dtype=np.float64)
        X[0] = Xbar[0]
        d, model, smap = self.data, self.model, self.map
        mujoco.mj_resetData(model, d)
        smap.to_mj(X[0], d.qpos, d.qvel)
        qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
        Xbar, Ubar = np.ascontiguousarray(Xbar, dtype=np.float64), np.ascontiguousarray(Ubar, dtype=np.float64)
        k, K = np.ascontiguousarray(k, dtype=np.float64), np.ascontiguousarray(K, dtype=np.float64)
        u_min, u_max = np.asarray(u_min, dtype=np.float64), np.asarray(u_max, dtype=np.float64)
        alpha = float(alpha)
        with self._pause():
            for t in range(T):
                feedback_control(t, X, Xbar, Ubar, k, K, alpha, u_min, u_max, U)
                ctrl[:] = U[t]
                mujoco.mj_step(model, d)
                smap.from_mj(qpos, qvel, X[t + 1], ref=X[t])
        return X, U

    # ------------------------------------------------------------------------------------------
    # Derivatives

    def linearize(self, X, U, out=None):
        """Jacobians of ``step`` along a trajectory: X [N(+1), n], U [N, m] -> A [N, n, n], B [N, n, m].

        ``out=(A, B)`` writes into given arrays instead of allocating.
        """
        U = np.ascontiguousarray(U, dtype=np.float64)
        X = np.asarray(X, dtype=np.float64)
        if U.ndim != 2 or U.shape[1] != self.m:
            raise InputError(f"U must be [N, {self.m}], got shape {U.shape}")
        N = U.shape[0]
        if X.ndim != 2 or X.shape[1] != self.n or X.shape[0] < N:
            raise InputError(f"X must be [N or N+1, {self.n}] with N = {N}, got shape {X.shape}")
        X = np.ascontiguousarray(X[:N])
        if out is None:
            A, B = np.empty((N, self.n, self.n)), np.empty((N, self.n, self.m))
        else:
            A, B = out
        if N == 0:
            return A, B
        if self.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
            Atan, Btan, X_next = self._tangent_fd_batched(X, U)
        else:
            Atan, Btan, X_next = self._tangent_fd_mjd(X, U)
        self.map.tangent_to_state(Atan, Btan, X, X_next, A, B)
        return A, B

    def tangent_jacobians(self, X, U):
        """MuJoCo-convention Jacobians ``A_tan [N, ndx, ndx]``, ``B_tan [N, ndx, m]`` and next states."""
        X = np.ascontiguousarray(np.asarray(X, dtype=np.float64)[:len(U)])
        U = np.ascontiguousarray(U, dtype=np.float64)
        if self.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
            return tuple(a.copy() for a in self._tangent_fd_batched(X, U))
        return self._tangent_fd_mjd(X, U)

    def _tangent_fd_mjd(self, X, U):
        N = U.shape[0]
        Atan = np.empty((N, self.ndx, self.ndx))
        Btan = np.empty((N, self.ndx, self.m))
        X_next = np.empty((N, self.n))
        d, model, smap = self.data, self.model, self.map
        with self._pause():
            for t in range(N):
                smap.to_mj(X[t], d.qpos, d.qvel)
                d.ctrl[:] = U[t]
                mujoco.mjd_transitionFD(model, d, self.eps, self.centered, Atan[t], Btan[t], None, None)
                mujoco.mj_step(model, d)
                smap.from_mj(d.qpos, d.qvel, X_next[t], ref=X[t])
        return Atan, Btan, X_next

    def _buffers(self, N):
        buf = self._cache.get(N)
        if buf is None:
            npert = 2 if self.centered else 1
            K = 1 + npert * (self.ndx + self.m)   # nominal, then state, then control nudges
            buf = {
                "K": K,
                "state0": np.zeros((N, K, self._nstate)),
                "ctrl": np.zeros((N, K, 1, self.m)),
                "next": np.empty((N * K, 1, self._nstate)),
                "sensor": np.empty((N * K, 1, self.model.nsensordata)),
                "models": [self.model] * (N * K),
                "Atan": np.empty((N, self.ndx, self.ndx)),
                "Btan": np.empty((N, self.ndx, self.m)),
            }
            # A few sizes: an iLQR-TF solve alternates between prompt-length and full-horizon batches.
            if len(self._cache) >= 4:
                self._cache.pop(next(iter(self._cache)))
            self._cache[N] = buf
        return buf

    def _tangent_fd_batched(self, X, U):
        """Centred (or forward) tangent-space differences of one RK4 step, all in one rollout."""
        N, nq, nv, ndx, m, eps = U.shape[0], self._nq, self._nv, self.ndx, self.m, self.eps
        buf = self._buffers(N)
        K, S0, C = buf["K"], buf["state0"], buf["ctrl"]
        qpos, qvel = self.map.to_mj_batch(X)
        S0[:, :, 0] = 0.0                                   # time
        S0[:, :, 1:1 + nq] = qpos[:, None, :]
        S0[:, :, 1 + nq:1 + nq + nv] = qvel[:, None, :]
        C[:, :, 0, :] = U[:, None, :]
        npert = 2 if self.centered else 1
        # Batch row of each column's nudges: column c (tangent coordinates, then controls)
        # is row plus[c] (+eps) and row minus[c] (-eps, centred) or the nominal row 0.
        plus = 1 + npert * np.arange(ndx + m)
        minus = plus + 1 if self.centered else None
        self._layout.nudge(S0[:, :, 1:1 + nq], plus[:nv], None if minus is None else minus[:nv], eps)
        vel = 1 + nq + np.arange(nv)
        S0[:, plus[nv:ndx], vel] += eps
        if self.centered:
            S0[:, minus[nv:ndx], vel] -= eps
        # Controls at a ctrlrange limit get mjd_transitionFD's treatment: a one-sided
        # difference on the side that stays in range, or a zero column if neither does.
        lim, lo, hi = self._limited, self.u_min, self.u_max
        fwd = ~lim | ((U >= lo) & (U + eps <= hi))          # [N, m]
        back = ~lim | ((U - eps >= lo) & (U <= hi))
        cu = np.arange(m)
        if self.centered:
            C[:, plus[ndx:], 0, cu] += eps
            C[:, minus[ndx:], 0, cu] -= eps
        else:
            usign = np.where(fwd, 1.0, -1.0)                 # forward, else backward
            C[:, plus[ndx:], 0, cu] += usign * eps
        with self._pause():
            self._roller.rollout(buf["models"], self._datas, S0.reshape(N * K, self._nstate),
                                 C.reshape(N * K, 1, m), control_spec=mujoco.mjtState.mjSTATE_CTRL.value,
                                 skip_checks=True, nstep=1, state=buf["next"], sensordata=buf["sensor"])
        nxt = buf["next"].reshape(N, K, self._nstate)
        qn = nxt[:, :, 1:1 + nq]
        vn = nxt[:, :, 1 + nq:1 + nq + nv]
        Atan, Btan = buf["Atan"], buf["Btan"]

        def columns(kp, km, scale):
            # d(next)/d(nudge) in tangent coordinates [dqpos (nv), dqvel (nv)], one row per column.
            out = np.empty((N, kp.size, ndx))
            self._layout.differentiate(qn[:, km], qn[:, kp], out[:, :, :nv], scale)
            out[:, :, nv:] = (vn[:, kp] - vn[:, km]) * scale
            return out

        nominal = np.zeros(ndx + m, dtype=int)
        cols = columns(plus, minus if self.centered else nominal, 0.5 / eps if self.centered else 1.0 / eps)
        Atan[:] = cols[:, :ndx].transpose(0, 2, 1)
        Btan[:] = cols[:, ndx:].transpose(0, 2, 1)
        if self.centered:
            only_f, only_b = fwd & ~back, back & ~fwd
            if np.any(only_f | only_b):
                one_f = columns(plus[ndx:], nominal[ndx:], 1.0 / eps).transpose(0, 2, 1)
                one_b = columns(nominal[ndx:], minus[ndx:], 1.0 / eps).transpose(0, 2, 1)
                Btan[:] = np.where(only_f[:, None, :], one_f, np.where(only_b[:, None, :], one_b, Btan))
        else:
            Btan *= usign[:, None, :]
        Btan[:] = np.where((fwd | back)[:, None, :], Btan, 0.0)
        X_next = self.map.from_mj_batch(qn[:, 0], vn[:, 0], ref=X)
        return Atan, Btan, X_next

    def __repr__(self) -> str:
        return (f"MujocoModel({self.system.name!r}, integrator={self.integrator!r}, dt={self.dt}, "
                f"eps={self.eps}, centered={self.centered})")
