"""Rotations and frame conventions (batched: leading axis B).

Quaternions are scalar-first ``q = [w, x, y, z]`` and rotate body vectors into the
world frame: ``v_world = R(q) v_body``. Inside the core the body frame is FRD and the
world frame NED (as in the paper and PX4). REP-103 data (FLU body, ENU world) is
converted at the edges with :func:`flu_enu_to_frd_ned_quat` and the vector helpers.
"""
from __future__ import annotations

import numpy as np


def _bilinear_tensors():
    # R(q) entries are quadratic forms of q (homogeneous form, exact for unit q)
    KR = np.zeros((4, 4, 3, 3))
    w, x, y, z = range(4)

    def put(i, j, r, c, v):
        KR[i, j, r, c] += v / 2
        KR[j, i, r, c] += v / 2

    for (i, j, v) in ((w, w, 1), (x, x, 1), (y, y, -1), (z, z, -1)):
        put(i, j, 0, 0, v)
    for (i, j, v) in ((w, w, 1), (x, x, -1), (y, y, 1), (z, z, -1)):
        put(i, j, 1, 1, v)
    for (i, j, v) in ((w, w, 1), (x, x, -1), (y, y, -1), (z, z, 1)):
        put(i, j, 2, 2, v)
    put(x, y, 0, 1, 2)
    put(w, z, 0, 1, -2)
    put(x, z, 0, 2, 2)
    put(w, y, 0, 2, 2)
    put(x, y, 1, 0, 2)
    put(w, z, 1, 0, 2)
    put(y, z, 1, 2, 2)
    put(w, x, 1, 2, -2)
    put(x, z, 2, 0, 2)
    put(w, y, 2, 0, -2)
    put(y, z, 2, 1, 2)
    put(w, x, 2, 1, 2)
    # Hamilton product (a (x) b)_k = sum_ij a_i b_j KQ[i, j, k]
    KQ = np.zeros((4, 4, 4))
    table = {(0, 0): (0, 1), (0, 1): (1, 1), (0, 2): (2, 1), (0, 3): (3, 1),
             (1, 0): (1, 1), (1, 1): (0, -1), (1, 2): (3, 1), (1, 3): (2, -1),
             (2, 0): (2, 1), (2, 1): (3, -1), (2, 2): (0, -1), (2, 3): (1, 1),
             (3, 0): (3, 1), (3, 1): (2, 1), (3, 2): (1, -1), (3, 3): (0, -1)}
    for (i, j), (k, v) in table.items():
        KQ[i, j, k] = v
    # cross product (a x b)_k = sum_ij a_i b_j eps_ijk
    KC = np.zeros((3, 3, 3))
    for (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        KC[i, j, k], KC[j, i, k] = 1.0, -1.0
    return KR.reshape(16, 9), KQ.reshape(16, 4), KC.reshape(9, 3)


# the coefficients of the bilinear forms above, public for the simulator's hot path:
#   quat_to_rotmat(q).ravel() = outer(q, q) @ ROTMAT_TENSOR            (16, 9)
#   quat_mul(a, b)            = outer(a, b) @ QUAT_MUL_TENSOR          (16, 4)
#   cross(a, b)               = outer(a, b) @ CROSS_TENSOR             (9, 3)
ROTMAT_TENSOR, QUAT_MUL_TENSOR, CROSS_TENSOR = _bilinear_tensors()


def _outer(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a[..., :, None] * b[..., None, :]).reshape(a.shape[:-1] + (a.shape[-1] * b.shape[-1],))


def _outer_rows(a: np.ndarray, b: np.ndarray | None = None) -> np.ndarray:
    """:func:`_outer` of (B, m) and (B, n) arrays (b = a if None), the same products
    computed on contiguous (m, B) rows -- one call with an inner loop over the batch instead
    of a broadcast with an inner loop of n -- and returned in C order (B, m n), like
    :func:`_outer`. Its products with the coefficient tensors below are then the same BLAS
    calls as the generic path's (a Fortran-order operand would make a transposed call,
    which some kernels -- OpenBLAS's AVX-512 small-matrix kernels -- sum in another order;
    checked bit for bit in test_frames)."""
    at = a.T.copy()
    bt = at if b is None else b.T.copy()
    return np.ascontiguousarray((at[:, None, :] * bt[None, :, :]).reshape(at.shape[0] * bt.shape[0], at.shape[1]).T)


def _is_batch(x: np.ndarray, n: int) -> bool:
    return x.ndim == 2 and x.shape[1] == n and x.shape[0] > 0


def quat_to_rotmat(q: np.ndarray) -> np.ndarray:
    """(B, 4) unit quaternions -> (B, 3, 3) rotation matrices body->world.

    Uses the homogeneous quadratic form (w^2 + x^2 - y^2 - z^2, ...), written as one
    matrix product so that small batches cost a few numpy calls.
    """
    q = np.asarray(q, dtype=float)
    if _is_batch(q, 4):
        return (_outer_rows(q) @ ROTMAT_TENSOR).reshape(q.shape[0], 3, 3)
    return (_outer(q, q) @ ROTMAT_TENSOR).reshape(q.shape[:-1] + (3, 3))


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a (x) b, shapes (..., 4)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if _is_batch(a, 4) and a.shape == b.shape:
        return _outer_rows(a, b) @ QUAT_MUL_TENSOR
    return _outer(a, b) @ QUAT_MUL_TENSOR


def quat_normalize(q: np.ndarray) -> np.ndarray:
    # np.linalg.norm(q, axis=-1, keepdims=True) by the same ufunc calls, without its overhead
    return q / np.sqrt(np.add.reduce(q * q, axis=-1, keepdims=True))


def euler_to_quat(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """ZYX (yaw-pitch-roll) Euler angles [rad] -> quaternion body->world."""
    cr, sr = np.cos(np.asarray(roll) / 2), np.sin(np.asarray(roll) / 2)
    cp, sp = np.cos(np.asarray(pitch) / 2), np.sin(np.asarray(pitch) / 2)
    cy, sy = np.cos(np.asarray(yaw) / 2), np.sin(np.asarray(yaw) / 2)
    return np.stack([cr * cp * cy + sr * sp * sy,
                     sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy], axis=-1)


def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """Quaternion -> (..., 3) ZYX Euler angles [roll, pitch, yaw] in rad."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def rotmat_to_euler(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation body->world -> ZYX Euler angles [roll, pitch, yaw] in rad."""
    return np.stack([np.arctan2(R[..., 2, 1], R[..., 2, 2]),
                     -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0)),
                     np.arctan2(R[..., 1, 0], R[..., 0, 0])], axis=-1)


def rotmat_to_quat(R: np.ndarray) -> np.ndarray:
    """(B, 3, 3) rotation matrices -> (B, 4) quaternions with w >= 0 (Shepperd)."""
    R = np.asarray(R, dtype=float)
    q = np.empty(R.shape[:-2] + (4,))
    tr = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    # four candidate magnitudes, pick the largest for stability
    cand = np.stack([1 + tr, 1 + R[..., 0, 0] - R[..., 1, 1] - R[..., 2, 2],
                     1 - R[..., 0, 0] + R[..., 1, 1] - R[..., 2, 2],
                     1 - R[..., 0, 0] - R[..., 1, 1] + R[..., 2, 2]], axis=-1)
    k = np.argmax(cand, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(cand, k[..., None], -1)[..., 0], 1e-300)) * 2
    r = R
    qs = [
        np.stack([s / 4, (r[..., 2, 1] - r[..., 1, 2]) / s,
                  (r[..., 0, 2] - r[..., 2, 0]) / s, (r[..., 1, 0] - r[..., 0, 1]) / s], -1),
        np.stack([(r[..., 2, 1] - r[..., 1, 2]) / s, s / 4,
                  (r[..., 0, 1] + r[..., 1, 0]) / s, (r[..., 0, 2] + r[..., 2, 0]) / s], -1),
        np.stack([(r[..., 0, 2] - r[..., 2, 0]) / s, (r[..., 0, 1] + r[..., 1, 0]) / s,
                  s / 4, (r[..., 1, 2] + r[..., 2, 1]) / s], -1),
        np.stack([(r[..., 1, 0] - r[..., 0, 1]) / s, (r[..., 0, 2] + r[..., 2, 0]) / s,
                  (r[..., 1, 2] + r[..., 2, 1]) / s, s / 4], -1),
    ]
    for i in range(4):
        q = np.where((k == i)[..., None], qs[i], q)
    return q * np.where(q[..., :1] < 0, -1.0, 1.0)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Batched cross product of (..., 3) arrays (cheaper than np.cross for small B)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if _is_batch(a, 3) and a.shape == b.shape:
        return _outer_rows(a, b) @ CROSS_TENSOR
    return _outer(a, b) @ CROSS_TENSOR


# ------------------------------------------------------------ REP-103 conversions
# ENU <-> NED swaps x/y and negates z; FLU <-> FRD negates y and z. Both are involutions.
ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """World vector ENU -> NED (and NED -> ENU: the map is its own inverse)."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


ned_to_enu = enu_to_ned


def flu_to_frd(v: np.ndarray) -> np.ndarray:
    """Body vector FLU -> FRD (and back)."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 0], -v[..., 1], -v[..., 2]], axis=-1)


frd_to_flu = flu_to_frd


def flu_enu_to_frd_ned_quat(q_enu_flu: np.ndarray) -> np.ndarray:
    """Attitude FLU->ENU (REP-103) to FRD->NED: R_ned_frd = T_ne R_enu_flu T_fb."""
    R = quat_to_rotmat(np.asarray(q_enu_flu, dtype=float))
    return rotmat_to_quat(ENU_TO_NED @ R @ FLU_TO_FRD)


frd_ned_to_flu_enu_quat = flu_enu_to_frd_ned_quat
