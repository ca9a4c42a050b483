"""Rotations (quattro_ros.systems.rotations) and the state maps built on them."""
import math

import numpy as np
import pytest

from quattro_ros.systems.base import InputError
from quattro_ros.systems import rotations as rot
from sim_bridge import state_maps as sm


def random_rpy(rng, n, pitch_max=1.5):
    return np.column_stack([rng.uniform(-math.pi, math.pi, n), rng.uniform(-pitch_max, pitch_max, n),
                            rng.uniform(-math.pi, math.pi, n)])


def test_rpy_quat_round_trip_and_matrix():
    rng = np.random.default_rng(0)
    rpy = random_rpy(rng, 500)
    q = rot.rpy_to_quat(rpy)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-15)
    # The quaternion is the rotation Rz(yaw) Ry(pitch) Rx(roll), built independently.
    np.testing.assert_allclose(rot.quat_to_mat(q), rot.rpy_to_mat(rpy), atol=1e-14)
    np.testing.assert_allclose(rot.quat_to_rpy(q), rpy, atol=1e-12)
    # -q is the same rotation.
    np.testing.assert_allclose(rot.quat_to_rpy(-q), rpy, atol=1e-12)
    # Unnormalised input is fine.
    np.testing.assert_allclose(rot.quat_to_rpy(3.0 * q), rpy, atol=1e-12)
    # The scalar forms (per step, per message) are the same functions.
    for a, qa in zip(rpy[:50], q[:50]):
        np.testing.assert_allclose(rot.rpy_to_quat_scalar(*a), qa, atol=1e-15)
        np.testing.assert_allclose(rot.quat_to_rpy_scalar(*(2.0 * qa), 0.0, 0.0, 0.0, False), a, atol=1e-12)


def test_canonical_ranges_and_yaw_wrap():
    q = rot.rpy_to_quat([0.1, 0.2, 1.5 * math.pi])
    np.testing.assert_allclose(rot.quat_to_rpy(q), [0.1, 0.2, -0.5 * math.pi], atol=1e-12)
    # pitch beyond pi/2 comes back on the other ZYX branch, same rotation.
    rpy = np.array([0.3, 2.0, 0.4])
    back = rot.quat_to_rpy(rot.rpy_to_quat(rpy))
    np.testing.assert_allclose(back, [0.3 - math.pi, math.pi - 2.0, 0.4 - math.pi], atol=1e-12)
    np.testing.assert_allclose(rot.rpy_to_mat(back), rot.rpy_to_mat(rpy), atol=1e-12)
    rng = np.random.default_rng(1)
    out = rot.quat_to_rpy(rng.normal(size=(1000, 4)))
    assert np.all(np.abs(out[:, [0, 2]]) <= math.pi) and np.all(np.abs(out[:, 1]) <= math.pi / 2)


def test_ref_unwraps_to_the_nearest_equivalent_angles():
    rng = np.random.default_rng(2)
    rpy = random_rpy(rng, 200, pitch_max=1.4)
    shifted = rpy + 2 * math.pi * rng.integers(-2, 3, size=rpy.shape)
    q = rot.rpy_to_quat(shifted)
    # With a reference near the true (shifted) angles, they come back unchanged.
    ref = shifted + rng.uniform(-0.3, 0.3, size=rpy.shape)
    np.testing.assert_allclose(rot.quat_to_rpy(q, ref=ref), shifted, atol=1e-11)
    # The scalar hot-path version agrees.
    m = sm.QuadrotorMap()
    x = np.zeros(12)
    for i in range(20):
        qpos = np.concatenate([[0, 0, 0], q[i]])
        r = np.zeros(12)
        r[6:9] = ref[i]
        m.from_mj(qpos, np.zeros(6), x, ref=r)
        np.testing.assert_allclose(x[6:9], shifted[i], atol=1e-11)
    # Crossing yaw = pi: continuous with a reference, wrapped without.
    q = rot.rpy_to_quat([0.0, 0.0, math.pi + 0.01])
    assert rot.quat_to_rpy(q)[2] == pytest.approx(-math.pi + 0.01)
    assert rot.quat_to_rpy(q, ref=[0, 0, math.pi - 0.01])[2] == pytest.approx(math.pi + 0.01)
    # A flip through pitch = pi/2 stays on the continuous branch given the previous angles.
    q = rot.rpy_to_quat([0.2, math.pi / 2 + 0.05, 0.1])
    np.testing.assert_allclose(rot.quat_to_rpy(q, ref=[0.2, math.pi / 2 - 0.01, 0.1]),
                               [0.2, math.pi / 2 + 0.05, 0.1], atol=1e-9)


def test_gimbal_lock_keeps_the_rotation():
    for pitch in (math.pi / 2, -math.pi / 2):
        rpy = np.array([0.3, pitch, -0.7])
        back = rot.quat_to_rpy(rot.rpy_to_quat(rpy))
        assert back[1] == pytest.approx(pitch, abs=1e-7)
        np.testing.assert_allclose(rot.rpy_to_mat(back), rot.rpy_to_mat(rpy), atol=1e-7)
        assert abs(np.linalg.det(rot.euler_rate_matrix(rpy))) < 1e-15   # det E = cos(pitch)
        # With a reference, yaw stays at the reference's and roll takes the rest.
        q = rot.rpy_to_quat(rpy)
        back = rot.quat_to_rpy(q, ref=[0.0, pitch, 0.5])
        assert back[2] == pytest.approx(0.5)
        np.testing.assert_allclose(rot.rpy_to_mat(back), rot.rpy_to_mat(rpy), atol=1e-7)
        x = np.zeros(12)
        sm.QuadrotorMap().from_mj(np.concatenate([[0, 0, 0], q]), np.zeros(6), x)
        np.testing.assert_allclose(rot.rpy_to_mat(x[6:9]), rot.rpy_to_mat(rpy), atol=1e-7)


def test_euler_rate_matrix_maps_rates_to_body_rates():
    """w_body from R^T dR/dt (finite differences of the rotation) equals E(rpy) rpy_dot."""
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(20):
        rpy = random_rpy(rng, 1, pitch_max=1.3)[0]
        rate = rng.normal(size=3)
        R = rot.rpy_to_mat(rpy)
        dR = (rot.rpy_to_mat(rpy + h * rate) - rot.rpy_to_mat(rpy - h * rate)) / (2 * h)
        S = R.T @ dR
        w = np.array([S[2, 1], S[0, 2], S[1, 0]])
        E = rot.euler_rate_matrix(rpy)
        np.testing.assert_allclose(E @ rate, w, atol=1e-8)
        np.testing.assert_allclose(rot.euler_rate_matrix_inv(rpy) @ E, np.eye(3), atol=1e-12)


def test_quat_exp_log_and_body_frame_tangent():
    rng = np.random.default_rng(4)
    v = rng.normal(size=(100, 3))
    v *= (rng.uniform(0, 3.0, 100) / np.linalg.norm(v, axis=1))[:, None]
    np.testing.assert_allclose(rot.quat_log(rot.quat_exp(v)), v, atol=1e-12)
    tiny = np.array([1e-9, -2e-9, 3e-10])
    np.testing.assert_allclose(rot.quat_log(rot.quat_exp(tiny)), tiny, rtol=1e-12)
    # A small body-frame rotation d_rot = E d_rpy: q(rpy + d) ~ q(rpy) * exp(E d).
    rpy = np.array([0.4, -0.3, 2.0])
    d = 1e-7 * np.array([1.0, -2.0, 0.5])
    q0, q1 = rot.rpy_to_quat(rpy), rot.rpy_to_quat(rpy + d)
    body = rot.quat_log(rot.quat_mul(rot.quat_conj(q0), q1))
    np.testing.assert_allclose(body, rot.euler_rate_matrix(rpy) @ d, atol=1e-13)


def test_state_map_lookup():
    assert sm.state_map("cartpole").n == 4 and sm.state_map("quadrotor").n == 12
    with pytest.raises(InputError, match="cartpole, quadrotor"):
        sm.state_map("segway")
