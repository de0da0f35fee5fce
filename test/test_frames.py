"""Frames: quaternion algebra and the FRD/NED <-> FLU/ENU (REP-103) conversions, both ways."""
import numpy as np
import pytest

from pifdi_estimators.frames import (cross, enu_to_ned, euler_to_quat, flu_enu_to_frd_ned_quat, flu_to_frd,
                                     frd_ned_to_flu_enu_quat, frd_to_flu, ned_to_enu, quat_mul, quat_normalize,
                                     quat_to_euler, quat_to_rotmat, rotmat_to_euler, rotmat_to_quat)


@pytest.fixture
def rng():
    return np.random.default_rng(5)


def test_rotation_matrix_is_orthonormal_and_matches_euler(rng):
    e = rng.uniform([-1, -0.7, -3], [1, 0.7, 3], (20, 3))
    q = euler_to_quat(e[:, 0], e[:, 1], e[:, 2])
    R = quat_to_rotmat(q)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(quat_to_euler(q), e, atol=1e-12)
    np.testing.assert_allclose(rotmat_to_euler(R), e, atol=1e-12)
    q2 = rotmat_to_quat(R)
    np.testing.assert_allclose(np.abs(np.sum(q2 * q, axis=1)), 1.0, atol=1e-12)   # same rotation (q or -q)
    # roll about body x: R = Rz(yaw) Ry(pitch) Rx(roll) (ZYX)
    r, p, y = 0.3, -0.2, 1.1
    Rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    Ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    Rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    np.testing.assert_allclose(quat_to_rotmat(euler_to_quat(r, p, y)[None])[0], Rz @ Ry @ Rx, atol=1e-12)


def test_quaternion_product_composes_rotations_and_cross_matches_numpy(rng):
    a = quat_normalize(rng.normal(size=(10, 4)))
    b = quat_normalize(rng.normal(size=(10, 4)))
    np.testing.assert_allclose(quat_to_rotmat(quat_mul(a, b)), quat_to_rotmat(a) @ quat_to_rotmat(b), atol=1e-12)
    u, v = rng.normal(size=(10, 3)), rng.normal(size=(10, 3))
    np.testing.assert_allclose(cross(u, v), np.cross(u, v), atol=1e-12)


def test_vector_conversions_both_ways(rng):
    v = rng.normal(size=(7, 3))
    np.testing.assert_allclose(ned_to_enu(enu_to_ned(v)), v)
    np.testing.assert_allclose(frd_to_flu(flu_to_frd(v)), v)
    np.testing.assert_allclose(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])     # east, north, up -> N, E, D
    np.testing.assert_allclose(flu_to_frd([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])    # left -> right, up -> down


def test_attitude_conversion_both_ways_preserves_physical_vectors(rng):
    """A body vector mapped to the world gives the same physical vector in either convention."""
    q_ned_frd = quat_normalize(rng.normal(size=(12, 4)))
    q_enu_flu = frd_ned_to_flu_enu_quat(q_ned_frd)
    v_frd = rng.normal(size=(12, 3))
    w_ned = (quat_to_rotmat(q_ned_frd) @ v_frd[:, :, None])[:, :, 0]
    w_enu = (quat_to_rotmat(q_enu_flu) @ frd_to_flu(v_frd)[:, :, None])[:, :, 0]
    np.testing.assert_allclose(enu_to_ned(w_enu), w_ned, atol=1e-12)
    back = flu_enu_to_frd_ned_quat(q_enu_flu)
    np.testing.assert_allclose(np.abs(np.sum(back * q_ned_frd, axis=1)), 1.0, atol=1e-12)
    # level, nose north in NED/FRD is level, nose north in ENU/FLU: yaw pi/2 from east
    q = flu_enu_to_frd_ned_quat(np.array([[1.0, 0, 0, 0]]))       # REP-103 identity: nose east
    np.testing.assert_allclose(quat_to_euler(q)[0], [0.0, 0.0, np.pi / 2], atol=1e-12)


@pytest.mark.parametrize("B", [1, 2, 3, 150, 151])
def test_batched_fast_paths_give_the_numbers_of_the_generic_products(B):
    """quat_to_rotmat, quat_mul and cross on (B, n) arrays build their outer products on
    contiguous rows; the results must be those of the generic broadcast, bit for bit."""
    from pifdi_estimators import frames as F
    rng = np.random.default_rng(B)
    for _ in range(20):
        x = rng.standard_normal((B, 19)) * rng.choice([1e-3, 1.0, 30.0])
        q, p, a, b = x[:, 6:10], x[:, 0:4], x[:, 10:13], x[:, 3:6]
        np.testing.assert_array_equal(F.quat_to_rotmat(q), (F._outer(q, q) @ F.ROTMAT_TENSOR).reshape(B, 3, 3))
        np.testing.assert_array_equal(F.quat_mul(q, p), F._outer(q, p) @ F.QUAT_MUL_TENSOR)
        np.testing.assert_array_equal(F.cross(a, b), F._outer(a, b) @ F.CROSS_TENSOR)
