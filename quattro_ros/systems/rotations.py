"""Rotations, one convention for the whole repository (the simulator's state maps and the
graph's message conversions both use this module).

numpy, and numba where it runs per step; no MuJoCo, no ROS.

Conventions
-----------
Quaternions are ``[w, x, y, z]`` (MuJoCo's order; ROS messages carry ``x, y, z, w``
and ``quattro_msgs_py.conversions`` reorders at the wire), unit norm, and rotate
body vectors into the world frame. Euler angles are ZYX, ``rpy = [roll, pitch,
yaw]`` with ``R = Rz(yaw) Ry(pitch) Rx(roll)``. ``quat_to_rpy`` returns the
canonical angles ``roll, yaw`` in ``[-pi, pi]`` and ``pitch`` in ``[-pi/2, pi/2]``:
this is what every controller reads, in the graph (a quaternion on the wire
cannot carry a turn count) and in ``quattro sim`` alike. With ``ref`` it returns
instead the equivalent angles nearest to ``ref`` (each angle unwrapped by
multiples of 2 pi, and the other ZYX branch ``(roll + pi, pi - pitch, yaw + pi)``
considered): the MuJoCo derivative provider needs that, so that a step that
crosses yaw = +-pi is a small change of the state.

Body rates: ``w_body = E(rpy) @ rpy_dot`` with

    E = [[1,  0,     -sin(p)       ],
         [0,  cos(r), sin(r) cos(p)],
         [0, -sin(r), cos(r) cos(p)]],   det E = cos(p).

A small body-frame rotation vector ``d`` (MuJoCo's tangent of a free joint,
``R' = R exp([d]x)``) relates to a small Euler change by ``d = E(rpy) d_rpy``.

Gimbal lock: at ``pitch = +-pi/2`` E is singular and only ``roll -+ yaw`` is
defined; when ``cos(pitch) < GIMBAL_EPS`` ``quat_to_rpy`` keeps yaw at 0 (or at
``ref``'s yaw) and puts the whole angle into roll. Near the lock Euler-angle
Jacobians blow up like ``1 / cos(pitch)``. The quadrotor model shares this
singularity; it is never near it in hover tasks.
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


def rpy_to_quat_scalar(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """``rpy_to_quat`` of one set of angles -> ``(w, x, y, z)``, in scalar maths: for a handful of
    floats per call (a simulator step, a message) numpy's per-call overhead would dominate."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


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


@nb.njit(cache=True)
def quat_to_rpy_scalar(w, x, y, z, ref_roll, ref_pitch, ref_yaw, use_ref):
    """``quat_to_rpy`` of one quaternion in scalar maths, compiled: it runs once per simulated step
    and once per state message. Returns (roll, pitch, yaw); ``ref_*`` are read only with ``use_ref``."""
    nrm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / nrm, x / nrm, y / nrm, z / nrm
    r21 = 2.0 * (w * x + y * z)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    roll = math.atan2(r21, r22)
    pitch = math.atan2(2.0 * (w * y - x * z), math.hypot(r21, r22))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    if math.hypot(r21, r22) < GIMBAL_EPS:
        yaw = ref_yaw if use_ref else 0.0
        r01, r11 = 2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z)
        roll = math.atan2(r01, r11) + yaw if pitch > 0.0 else math.atan2(-r01, r11) - yaw
    if use_ref:
        # The nearest of the two ZYX branches (roll, pitch, yaw) and (roll + pi, pi - pitch, yaw + pi).
        a0, a1, a2 = _nearest(roll, ref_roll), _nearest(pitch, ref_pitch), _nearest(yaw, ref_yaw)
        b0, b1, b2 = (_nearest(roll + math.pi, ref_roll), _nearest(math.pi - pitch, ref_pitch),
                      _nearest(yaw + math.pi, ref_yaw))
        da = (a0 - ref_roll) ** 2 + (a1 - ref_pitch) ** 2 + (a2 - ref_yaw) ** 2
        db = (b0 - ref_roll) ** 2 + (b1 - ref_pitch) ** 2 + (b2 - ref_yaw) ** 2
        if db < da:
            return b0, b1, b2
        return a0, a1, a2
    return roll, pitch, yaw
