"""Our state vectors <-> MuJoCo's (qpos, qvel).

numpy, and numba for the per-step quadrotor conversion; nothing here imports MuJoCo.
Rotations and their conventions are those of ``quattro_ros.systems.rotations``.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from quattro_ros.systems.rotations import euler_rate_matrix, euler_rate_matrix_inv, quat_to_rpy, \
    quat_to_rpy_scalar, rpy_to_quat, rpy_to_quat_scalar

# ----------------------------------------------------------------------------------------------
# Per-system maps between our state vector and MuJoCo's qpos/qvel.


class StateMap:
    """How one system's state ``x [n]`` sits in MuJoCo's ``qpos [nq]``, ``qvel [nv]``.

    ``perm[i]`` is the index, in MuJoCo's tangent ordering ``[dqpos (nv), dqvel (nv)]``,
    of our coordinate ``i`` (for rotations: the tangent block our Euler angles map to
    through ``E``).
    """

    name: str
    n: int
    nq: int
    nv: int
    perm: np.ndarray

    def to_mj(self, x, qpos, qvel) -> None:
        """Write ``x`` into ``qpos`` and ``qvel`` in place."""
        raise NotImplementedError

    def from_mj(self, qpos, qvel, out, ref=None) -> np.ndarray:
        """Write the state of ``qpos, qvel`` into ``out [n]`` (angles nearest ``ref [n]`` if given)."""
        raise NotImplementedError

    def to_mj_batch(self, X) -> tuple[np.ndarray, np.ndarray]:
        """``X [N, n]`` -> ``qpos [N, nq]``, ``qvel [N, nv]``."""
        raise NotImplementedError

    def from_mj_batch(self, qpos, qvel, ref=None) -> np.ndarray:
        """``qpos [N, nq]``, ``qvel [N, nv]`` -> ``X [N, n]``."""
        raise NotImplementedError

    def tangent_to_state(self, Atan, Btan, X_in, X_out, A, B) -> None:
        """Jacobians in MuJoCo's tangent space -> in our coordinates, by the chain rule.

        ``Atan [N, 2nv, 2nv]``, ``Btan [N, 2nv, m]`` (as ``mjd_transitionFD`` writes them),
        ``X_in [N, n]`` the linearization points, ``X_out [N, n]`` the next states as
        our step returns them; writes ``A [N, n, n]``, ``B [N, n, m]``.
        """
        p = self.perm
        A[:] = Atan[:, p[:, None], p[None, :]]
        B[:] = Btan[:, p, :]


class CartpoleMap(StateMap):
    """``x = [x, xdot, theta, thetadot]``; ``qpos = [cart_slider, pole_hinge]``, qvel likewise."""

    name = "cartpole"
    n, nq, nv = 4, 2, 2
    perm = np.array([0, 2, 1, 3])

    def to_mj(self, x, qpos, qvel):
        qpos[0] = x[0]
        qpos[1] = x[2]
        qvel[0] = x[1]
        qvel[1] = x[3]

    def from_mj(self, qpos, qvel, out, ref=None):
        # The hinge angle is a real number in MuJoCo (no wrapping), so neither are we.
        out[0] = qpos[0]
        out[1] = qvel[0]
        out[2] = qpos[1]
        out[3] = qvel[1]
        return out

    def to_mj_batch(self, X):
        X = np.asarray(X, dtype=np.float64)
        return np.ascontiguousarray(X[:, [0, 2]]), np.ascontiguousarray(X[:, [1, 3]])

    def from_mj_batch(self, qpos, qvel, ref=None):
        X = np.empty(qpos.shape[:-1] + (4,))
        X[..., 0] = qpos[..., 0]
        X[..., 1] = qvel[..., 0]
        X[..., 2] = qpos[..., 1]
        X[..., 3] = qvel[..., 1]
        return X


class QuadrotorMap(StateMap):
    """``x = [p, v (world), rpy, w (body)]``; free joint ``qpos = [p, quat]``, ``qvel = [v world, w body]``.

    Tangent ordering ``[dp, d_rot (body rotation vector), dv, dw]``.
    """

    name = "quadrotor"
    n, nq, nv = 12, 7, 6
    perm = np.array([0, 1, 2, 6, 7, 8, 3, 4, 5, 9, 10, 11])

    def to_mj(self, x, qpos, qvel):
        qpos[0] = x[0]
        qpos[1] = x[1]
        qpos[2] = x[2]
        qpos[3], qpos[4], qpos[5], qpos[6] = rpy_to_quat_scalar(x[6], x[7], x[8])
        qvel[0:3] = x[3:6]
        qvel[3:6] = x[9:12]

    def from_mj(self, qpos, qvel, out, ref=None):
        if ref is None:
            _quadrotor_from_mj(qpos, qvel, out, out, False)
        else:
            _quadrotor_from_mj(qpos, qvel, out, np.asarray(ref, dtype=np.float64), True)
        return out

    def to_mj_batch(self, X):
        X = np.asarray(X, dtype=np.float64)
        qpos = np.empty(X.shape[:-1] + (7,))
        qpos[..., :3] = X[..., :3]
        qpos[..., 3:] = rpy_to_quat(X[..., 6:9])
        qvel = np.empty(X.shape[:-1] + (6,))
        qvel[..., :3] = X[..., 3:6]
        qvel[..., 3:] = X[..., 9:12]
        return qpos, qvel

    def from_mj_batch(self, qpos, qvel, ref=None):
        X = np.empty(qpos.shape[:-1] + (12,))
        X[..., :3] = qpos[..., :3]
        X[..., 3:6] = qvel[..., :3]
        X[..., 6:9] = quat_to_rpy(qpos[..., 3:7], None if ref is None else np.asarray(ref)[..., 6:9])
        X[..., 9:] = qvel[..., 3:]
        return X

    def tangent_to_state(self, Atan, Btan, X_in, X_out, A, B):
        # A_ours = Tout^-1 A_tan Tin, Tin = blockdiag(I, E(rpy_in), I) in our ordering.
        super().tangent_to_state(Atan, Btan, X_in, X_out, A, B)
        r = slice(6, 9)
        A[:, :, r] = A[:, :, r] @ euler_rate_matrix(X_in[:, r])
        Winv = euler_rate_matrix_inv(X_out[:, r])
        A[:, r, :] = Winv @ A[:, r, :]
        B[:, r, :] = Winv @ B[:, r, :]


@nb.njit(cache=True)
def _quadrotor_from_mj(qpos, qvel, out, ref, use_ref):
    """``QuadrotorMap.from_mj`` compiled: it runs once per simulated step."""
    roll, pitch, yaw = quat_to_rpy_scalar(qpos[3], qpos[4], qpos[5], qpos[6], ref[6], ref[7], ref[8], use_ref)
    for i in range(3):
        out[i] = qpos[i]
        out[3 + i] = qvel[i]
        out[9 + i] = qvel[3 + i]
    out[6], out[7], out[8] = roll, pitch, yaw


MAPS = {"cartpole": CartpoleMap, "quadrotor": QuadrotorMap}


def state_map(system_name: str) -> StateMap:
    """The ``StateMap`` of ``cartpole`` or ``quadrotor``."""
    from quattro_ros.systems.base import InputError

    try:
        return MAPS[system_name]()
    except KeyError:
        raise InputError(f"no MuJoCo state map for system {system_name!r}; "
                         f"choose one of {', '.join(MAPS)}") from None
