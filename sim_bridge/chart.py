"""``ChartMap``: any MJCF's ``(qpos, qvel)`` as a flat state vector the solvers can subtract.

The solvers work in a vector space: they subtract states (``x - x_ref``, ``x - x_bar``) and
need ``A [n, n]`` on that space. MuJoCo's ``qpos`` is not one as soon as the model has a
free or ball joint (a quaternion has 4 numbers and 3 degrees of freedom). A task robot's
state is therefore MuJoCo's tangent space around one fixed configuration, the chart's
``origin`` (the task's goal):

    x = [ dq (nv), qvel (nv) ],   dq = mj_differentiatePos(origin -> qpos),
    qpos = mj_integratePos(origin, dq),

so ``n = 2 nv``. For hinge and slide joints ``dq`` is ``qpos - origin`` exactly. For a
quaternion ``dq`` is the rotation vector ``phi`` of ``origin^-1 q`` in the body frame, which
MuJoCo's tangent uses too; ``x - x_goal`` is then exactly MuJoCo's tangent-space error to
the goal. The chart covers every orientation less than half a turn (pi rad) from the
goal's; the summaries' ``final_state_error`` is the norm of ``x - x_goal``.

Jacobians: MuJoCo's finite differences perturb along the tangent space *at* the state,
``q' = q exp(delta)``. In the chart ``q = origin exp(phi)``, and
``origin exp(phi + dphi) = q exp(Jr(phi) dphi)`` with ``Jr`` the right Jacobian of SO(3), so
``A_chart = Jr(phi_next)^-1 A_tan Jr(phi)`` and ``B_chart = Jr(phi_next)^-1 B_tan`` on the
rotation rows and columns; everything else is the identity.
"""
from __future__ import annotations

import mujoco
import numpy as np

from quattro_ros.systems.rotations import quat_conj, quat_exp, quat_log, quat_mul


def _skew(v: np.ndarray) -> np.ndarray:
    """``[v]x`` for ``v [..., 3]`` -> ``[..., 3, 3]``."""
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def so3_right_jacobian(phi: np.ndarray, inverse: bool = False) -> np.ndarray:
    """``Jr(phi)`` (or its inverse) for rotation vectors ``phi [..., 3]`` -> ``[..., 3, 3]``."""
    phi = np.asarray(phi, dtype=np.float64)
    th2 = np.einsum("...i,...i->...", phi, phi)
    th = np.sqrt(th2)
    small = th < 1e-4
    safe = np.where(small, 1.0, th)
    if inverse:
        # 1/th^2 - (1 + cos th) / (2 th sin th), with its series near 0.
        c1 = -0.5 * np.ones_like(th)
        c2 = np.where(small, 1.0 / 12.0 + th2 / 720.0,
                      1.0 / safe ** 2 - (1.0 + np.cos(safe)) / (2.0 * safe * np.sin(safe)))
    else:
        c1 = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(safe)) / safe ** 2)
        c2 = np.where(small, 1.0 / 6.0 - th2 / 120.0, (safe - np.sin(safe)) / safe ** 3)
    S = _skew(phi)
    eye = np.broadcast_to(np.eye(3), S.shape)
    return eye - c1[..., None, None] * S + c2[..., None, None] * (S @ S)


def joint_layout(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(scalar_q, scalar_v, quat_q, quat_v): qpos and tangent indices of every plain coordinate (slide,
    hinge, a free joint's position), and where each quaternion starts in qpos and its 3 tangent entries."""
    sq, sv, qq, qv = [], [], [], []
    for j in range(model.njnt):
        kind, qa, va = int(model.jnt_type[j]), model.jnt_qposadr[j], model.jnt_dofadr[j]
        if kind == int(mujoco.mjtJoint.mjJNT_FREE):
            sq += [qa, qa + 1, qa + 2]
            sv += [va, va + 1, va + 2]
            qq.append(qa + 3)
            qv.append(va + 3)
        elif kind == int(mujoco.mjtJoint.mjJNT_BALL):
            qq.append(qa)
            qv.append(va)
        else:
            sq.append(qa)
            sv.append(va)
    return tuple(np.array(v, dtype=int) for v in (sq, sv, qq, qv))


class ChartMap:
    """A task robot's state ``x [2 nv]`` <-> MuJoCo's ``qpos [nq]``, ``qvel [nv]`` (module docstring).

    The interface is the shipped systems' ``StateMap`` (``sim_bridge.state_maps``).
    ``quat_q`` / ``quat_v``: where each quaternion starts in ``qpos`` and its 3 tangent
    entries in ``dq``; ``scalar_q`` / ``scalar_v`` likewise for every plain coordinate.
    """

    def __init__(self, model: mujoco.MjModel, origin: np.ndarray):
        self.model = model
        self.nq, self.nv = int(model.nq), int(model.nv)
        self.n = 2 * self.nv
        self.origin = np.array(origin, dtype=np.float64)
        self.name = "chart"
        self.scalar_q, self.scalar_v, self.quat_q, self.quat_v = joint_layout(model)
        self.flat = self.quat_q.size == 0   # hinge and slide joints only: the chart is a shift
        self._origin_quats = np.stack([self.origin[q:q + 4] for q in self.quat_q]) if self.quat_q.size \
            else np.zeros((0, 4))

    # -- one state -------------------------------------------------------------------------------
    def to_mj(self, x, qpos, qvel) -> None:
        """Write ``x`` into ``qpos`` and ``qvel`` in place (``mj_integratePos`` from the origin)."""
        qpos[:] = self.origin
        mujoco.mj_integratePos(self.model, qpos, np.ascontiguousarray(x[:self.nv], dtype=np.float64), 1.0)
        qvel[:] = x[self.nv:]

    def from_mj(self, qpos, qvel, out, ref=None) -> np.ndarray:
        """Write the chart coordinates of ``qpos, qvel`` into ``out [2 nv]`` (``mj_differentiatePos``)."""
        if self.flat:
            np.subtract(qpos, self.origin, out=out[:self.nv])
        else:
            mujoco.mj_differentiatePos(self.model, out[:self.nv], 1.0, self.origin, np.asarray(qpos))
        out[self.nv:] = qvel
        return out

    # -- batches ---------------------------------------------------------------------------------
    def to_mj_batch(self, X) -> tuple[np.ndarray, np.ndarray]:
        """``X [N, 2 nv]`` -> ``qpos [N, nq]``, ``qvel [N, nv]``."""
        X = np.asarray(X, dtype=np.float64)
        qpos = np.empty(X.shape[:-1] + (self.nq,))
        qpos[..., self.scalar_q] = self.origin[self.scalar_q] + X[..., self.scalar_v]
        for k, (qa, va) in enumerate(zip(self.quat_q, self.quat_v)):
            qpos[..., qa:qa + 4] = quat_mul(self._origin_quats[k], quat_exp(X[..., va:va + 3]))
        return qpos, np.ascontiguousarray(X[..., self.nv:])

    def from_mj_batch(self, qpos, qvel, ref=None) -> np.ndarray:
        """``qpos [N, nq]``, ``qvel [N, nv]`` -> ``X [N, 2 nv]``."""
        qpos = np.asarray(qpos, dtype=np.float64)
        X = np.empty(qpos.shape[:-1] + (self.n,))
        X[..., self.scalar_v] = qpos[..., self.scalar_q] - self.origin[self.scalar_q]
        for k, (qa, va) in enumerate(zip(self.quat_q, self.quat_v)):
            X[..., va:va + 3] = quat_log(quat_mul(quat_conj(self._origin_quats[k]), qpos[..., qa:qa + 4]))
        X[..., self.nv:] = qvel
        return X

    def tangent_to_state(self, Atan, Btan, X_in, X_out, A, B) -> None:
        """MuJoCo's tangent-space Jacobians -> the chart's (module docstring)."""
        A[:] = Atan
        B[:] = Btan
        if self.flat:
            return
        for va in self.quat_v:
            r = slice(va, va + 3)
            A[:, :, r] = A[:, :, r] @ so3_right_jacobian(X_in[:, r])
            Jinv = so3_right_jacobian(X_out[:, r], inverse=True)
            A[:, r, :] = Jinv @ A[:, r, :]
            B[:, r, :] = Jinv @ B[:, r, :]

    def state_jacobian(self, X) -> np.ndarray | None:
        """``d tangent / d chart [N, 2 nv, 2 nv]`` at ``X [N, 2 nv]``, or None where it is the identity."""
        if self.flat:
            return None
        X = np.asarray(X, dtype=np.float64)
        T = np.broadcast_to(np.eye(self.n), X.shape[:-1] + (self.n, self.n)).copy()
        for va in self.quat_v:
            r = slice(va, va + 3)
            T[..., r, r] = so3_right_jacobian(X[..., r])
        return T
