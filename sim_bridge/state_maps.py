"""Our state vectors <-> MuJoCo's (qpos, qvel), and the rotation maths between them.

numpy, and numba for the per-step quadrotor conversion; nothing here imports MuJoCo.

Conventions
-----------
Quaternions are ``[w, x, y, z]`` (MuJoCo's order), unit norm, and rotate body
vectors into the world frame. Euler angles are ZYX, ``rpy = [roll, pitch, yaw]``
with ``R = Rz(yaw) Ry(pitch) Rx(roll)``. ``quat_to_rpy`` returns the canonical
angles ``roll, yaw`` in ``[-pi, pi]`` and ``pitch`` in ``[-pi/2, pi/2]``; with
``ref`` it returns instead the equivalent angles nearest to ``ref`` (each angle
unwrapped by multiples of 2 pi, and the other ZYX branch
``(roll + pi, pi - pitch, yaw + pi)`` considered), which is what a trajectory
needs to stay continuous when it crosses yaw = +-pi.

Body rates: ``w_body = E(rpy) @ rpy_dot`` with

    E = [[1,  0,     -sin(p)       ],
         [0,  cos(r), sin(r) cos(p)],
         [0, -sin(r), cos(r) cos(p)]],   det E = cos(p).

A small body-frame rotation vector ``d`` (MuJoCo's tangent of a free joint,
``R' = R exp([d]x)``) relates to a small Euler change by ``d = E(rpy) d_rpy``.

Gimbal lock: at ``pitch = +-pi/2`` E is singular and only ``roll -+ yaw`` is
defined; when ``cos(pitch) < GIMBAL_EPS`` ``quat_to_rpy`` keeps yaw at 0 (or at
``ref``'s yaw) and puts the whole angle into roll. Near the lock Euler-angle
Jacobians blow up like ``1 / cos(pitch)``. The quadrotor model shares this singularity; it is never
near it in hover tasks.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

TWO_PI = 2.0 * math.pi
# Below this cos(pitch) the ZYX angles are treated as gimbal-locked. It balances the two
# errors: the generic formulas lose ~1e-16 / cos(pitch) rad, the locked branch ~cos(pitch).
GIMBAL_EPS = 1e-8


def wrap_angle(a):
    """Angle(s) wrapped to ``[-pi, pi)``."""
    return (np.asarray(a) + math.pi) % TWO_PI - math.pi


# ----------------------------------------------------------------------------------------------
# Vectorised conversions, over any leading dimensions.


def rpy_to_quat(rpy) -> np.ndarray:
    """ZYX Euler angles ``[..., 3]`` -> unit quaternions ``[..., 4]`` (w, x, y, z)."""
    rpy = np.asarray(rpy, dtype=np.float64)
    h = 0.5 * rpy
    cr, sr = np.cos(h[..., 0]), np.sin(h[..., 0])
    cp, sp = np.cos(h[..., 1]), np.sin(h[..., 1])
    cy, sy = np.cos(h[..., 2]), np.sin(h[..., 2])
    q = np.empty(rpy.shape[:-1] + (4,))
    q[..., 0] = cr * cp * cy + sr * sp * sy
    q[..., 1] = sr * cp * cy - cr * sp * sy
    q[..., 2] = cr * sp * cy + sr * cp * sy
    q[..., 3] = cr * cp * sy - sr * sp * cy
    return q


@nb.vectorize(["float64(float64, float64)"], cache=True)
def _nearest(a, ref):
    """The angle equal to ``a`` modulo 2 pi nearest to ``ref`` (on arrays, and in compiled code)."""
    return ref + (a - ref + math.pi) % TWO_PI - math.pi


def quat_to_rpy(q, ref=None) -> np.ndarray:
    """Quaternions ``[..., 4]`` (need not be normalised) -> ZYX Euler angles ``[..., 3]``.

    Without ``ref`` the canonical angles (see the module docstring); with
    ``ref [..., 3]`` the equivalent angles nearest to it.
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r21 = 2.0 * (w * x + y * z)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    r20 = 2.0 * (x * z - w * y)        # -sin(pitch)
    r10 = 2.0 * (w * z + x * y)
    r00 = 1.0 - 2.0 * (y * y + z * z)
    rpy = np.empty(q.shape[:-1] + (3,))
    rpy[..., 0] = np.arctan2(r21, r22)
    # atan2 rather than asin: asin loses half the digits near pitch = +-pi/2.
    rpy[..., 1] = np.arctan2(-r20, np.hypot(r21, r22))
    rpy[..., 2] = np.arctan2(r10, r00)
    if ref is not None:
        ref = np.broadcast_to(np.asarray(ref, dtype=np.float64), rpy.shape)
    # Gimbal lock: only roll -+ yaw is defined; keep yaw (0, or ref's) and solve for roll.
    locked = np.hypot(r21, r22) < GIMBAL_EPS
    if np.any(locked):
        yaw = np.zeros(rpy.shape[:-1]) if ref is None else ref[..., 2]
        r01 = 2.0 * (x * y - w * z)
        r11 = 1.0 - 2.0 * (x * x + z * z)
        up = -r20 > 0.0
        roll = np.where(up, np.arctan2(r01, r11) + yaw, np.arctan2(-r01, r11) - yaw)
        rpy[..., 0] = np.where(locked, roll, rpy[..., 0])
        rpy[..., 2] = np.where(locked, yaw, rpy[..., 2])
    if ref is None:
        return rpy
    a = _nearest(rpy, ref)
    alt = rpy + np.array([math.pi, 0.0, math.pi])
    alt[..., 1] = math.pi - rpy[..., 1]
    b = _nearest(alt, ref)
    use_b = np.sum((b - ref) ** 2, axis=-1) < np.sum((a - ref) ** 2, axis=-1)
    return np.where(use_b[..., None], b, a)


def quat_to_mat(q) -> np.ndarray:
    """Unit quaternions ``[..., 4]`` -> rotation matrices ``[..., 3, 3]`` (body -> world)."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def rpy_to_mat(rpy) -> np.ndarray:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` as ``[..., 3, 3]``, straight from the angles (for tests)."""
    rpy = np.asarray(rpy, dtype=np.float64)
    cr, sr = np.cos(rpy[..., 0]), np.sin(rpy[..., 0])
    cp, sp = np.cos(rpy[..., 1]), np.sin(rpy[..., 1])
    cy, sy = np.cos(rpy[..., 2]), np.sin(rpy[..., 2])
    R = np.empty(rpy.shape[:-1] + (3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


def euler_rate_matrix(rpy) -> np.ndarray:
    """``E(rpy) [..., 3, 3]`` with ``w_body = E @ rpy_dot`` (and ``d_tangent = E @ d_rpy``)."""
    rpy = np.asarray(rpy, dtype=np.float64)
    cr, sr = np.cos(rpy[..., 0]), np.sin(rpy[..., 0])
    cp, sp = np.cos(rpy[..., 1]), np.sin(rpy[..., 1])
    E = np.zeros(rpy.shape[:-1] + (3, 3))
    E[..., 0, 0] = 1.0
    E[..., 0, 2] = -sp
    E[..., 1, 1] = cr
    E[..., 1, 2] = sr * cp
    E[..., 2, 1] = -sr
    E[..., 2, 2] = cr * cp
    return E


def euler_rate_matrix_inv(rpy) -> np.ndarray:
    """``E(rpy)^-1 [..., 3, 3]``: ``rpy_dot = E^-1 @ w_body``; singular at pitch = +-pi/2."""
    rpy = np.asarray(rpy, dtype=np.float64)
    cr, sr = np.cos(rpy[..., 0]), np.sin(rpy[..., 0])
    cp, tp = np.cos(rpy[..., 1]), np.tan(rpy[..., 1])
    W = np.zeros(rpy.shape[:-1] + (3, 3))
    W[..., 0, 0] = 1.0
    W[..., 0, 1] = sr * tp
    W[..., 0, 2] = cr * tp
    W[..., 1, 1] = cr
    W[..., 1, 2] = -sr
    W[..., 2, 1] = sr / cp
    W[..., 2, 2] = cr / cp
    return W


def quat_mul(a, b) -> np.ndarray:
    """Hamilton product ``a * b`` over ``[..., 4]``."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def quat_exp(v) -> np.ndarray:
    """Rotation vectors ``[..., 3]`` -> unit quaternions (``exp`` of the half angle)."""
    v = np.asarray(v, dtype=np.float64)
    angle = np.linalg.norm(v, axis=-1)
    half = 0.5 * angle
    # sin(half)/angle -> 1/2 as angle -> 0; the series keeps full precision for tiny angles.
    small = angle < 1e-6
    safe = np.where(small, 1.0, angle)
    k = np.where(small, 0.5 - angle * angle / 48.0, np.sin(half) / safe)
    q = np.empty(v.shape[:-1] + (4,))
    q[..., 0] = np.cos(half)
    q[..., 1:] = k[..., None] * v
    return q


def quat_log(q) -> np.ndarray:
    """Unit quaternions ``[..., 4]`` -> rotation vectors ``[..., 3]`` (shortest, angle <= pi)."""
    q = np.asarray(q, dtype=np.float64)
    q = np.where(q[..., :1] < 0.0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 0])
    small = s < 1e-12
    k = np.where(small, 2.0 / np.maximum(q[..., 0], 1e-300), angle / np.where(small, 1.0, s))
    return k[..., None] * q[..., 1:]


def quat_conj(q) -> np.ndarray:
    q = np.array(q, dtype=np.float64)
    q[..., 1:] *= -1.0
    return q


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
        # Scalar math: a handful of floats per step is faster than numpy's per-call overhead.
        hr, hp, hy = 0.5 * x[6], 0.5 * x[7], 0.5 * x[8]
        cr, sr = math.cos(hr), math.sin(hr)
        cp, sp = math.cos(hp), math.sin(hp)
        cy, sy = math.cos(hy), math.sin(hy)
        qpos[0] = x[0]
        qpos[1] = x[1]
        qpos[2] = x[2]
        qpos[3] = cr * cp * cy + sr * sp * sy
        qpos[4] = sr * cp * cy - cr * sp * sy
        qpos[5] = cr * sp * cy + sr * cp * sy
        qpos[6] = cr * cp * sy - sr * sp * cy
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
    """``QuadrotorMap.from_mj`` in scalar maths, compiled: it runs once per simulated step."""
    w, x, y, z = qpos[3], qpos[4], qpos[5], qpos[6]
    nrm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / nrm, x / nrm, y / nrm, z / nrm
    r21 = 2.0 * (w * x + y * z)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    roll = math.atan2(r21, r22)
    pitch = math.atan2(2.0 * (w * y - x * z), math.hypot(r21, r22))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    if math.hypot(r21, r22) < GIMBAL_EPS:
        yaw = ref[8] if use_ref else 0.0
        r01, r11 = 2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z)
        roll = math.atan2(r01, r11) + yaw if pitch > 0.0 else math.atan2(-r01, r11) - yaw
    if use_ref:
        # The nearest of the two ZYX branches (roll, pitch, yaw) and (roll + pi, pi - pitch, yaw + pi).
        r0, p0, y0 = ref[6], ref[7], ref[8]
        a0, a1, a2 = _nearest(roll, r0), _nearest(pitch, p0), _nearest(yaw, y0)
        b0, b1, b2 = _nearest(roll + math.pi, r0), _nearest(math.pi - pitch, p0), _nearest(yaw + math.pi, y0)
        da = (a0 - r0) ** 2 + (a1 - p0) ** 2 + (a2 - y0) ** 2
        db = (b0 - r0) ** 2 + (b1 - p0) ** 2 + (b2 - y0) ** 2
        roll, pitch, yaw = (b0, b1, b2) if db < da else (a0, a1, a2)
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
