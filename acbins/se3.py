"""SE(3) helpers, vectorised over any leading shape ``(..., 4, 4)``.

Units are metres. Quaternions are ``(w, x, y, z)`` with ``w >= 0`` (see
:data:`acbins.conventions.QUATERNION_ORDER`).
"""

from __future__ import annotations

import numpy as np

from acbins.conventions import APPROACH_AXIS


def inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms ``(..., 4, 4)``, using ``R^T`` (no general matrix inverse)."""
    T = np.asarray(T)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1
    return out


def compose(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` with broadcasting over the leading axes."""
    return np.matmul(A, B)


def transform_points(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Apply ``T (..., 4, 4)`` to points ``p (..., N, 3)``: returns ``(..., N, 3)``."""
    T = np.asarray(T)
    p = np.asarray(p)
    return np.einsum("...ij,...nj->...ni", T[..., :3, :3], p) + T[..., None, :3, 3]


def approach(T: np.ndarray) -> np.ndarray:
    """Approach direction (third rotation column, the grasp's +z) of poses ``(..., 4, 4)``."""
    return np.asarray(T)[..., :3, APPROACH_AXIS]


def rigidity_error(T: np.ndarray) -> np.ndarray:
    """How far each ``(..., 4, 4)`` is from a rigid transform (max abs deviation), shape ``(...)``.

    Checks ``R^T R = I``, ``det R = +1`` and the bottom row ``[0, 0, 0, 1]``; non-finite input
    gives ``inf``.
    """
    T = np.asarray(T, dtype=np.float64)
    finite = np.isfinite(T).all(axis=(-1, -2))
    T = np.where(finite[..., None, None], T, 0.0)  # keep NaN out of det/matmul; inf below
    R = T[..., :3, :3]
    eye = np.eye(3)
    orth = np.abs(np.swapaxes(R, -1, -2) @ R - eye).max(axis=(-1, -2))
    det = np.abs(np.linalg.det(R) - 1.0)
    bottom = np.abs(T[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=-1)
    err = np.maximum(np.maximum(orth, det), bottom)
    return np.where(finite, err, np.inf)


def is_rigid(T: np.ndarray, atol: float = 1e-4) -> np.ndarray:
    """Boolean ``(...)``: finite, orthonormal rotation with det +1, bottom row ``[0,0,0,1]``."""
    return rigidity_error(T) <= atol


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` (w, x, y, z; w >= 0) of rotations ``(..., 3, 3)``.

    Shepperd's method: picks the numerically largest of w, x, y, z per element.
    """
    R = np.asarray(R, dtype=np.float64)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    # 4 * (w^2, x^2, y^2, z^2), one of which is at least 1
    cands = np.stack([1 + tr, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    k = np.argmax(cands, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(cands, k[..., None], -1)[..., 0], 1e-300)) * 2
    m01, m02, m10, m12, m20, m21 = (
        R[..., 0, 1], R[..., 0, 2], R[..., 1, 0], R[..., 1, 2], R[..., 2, 0], R[..., 2, 1]
    )
    q = np.empty((*R.shape[:-2], 4))
    # each row: (w, x, y, z) for the case where that component is the largest
    cases = [
        (s / 4, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s),
        ((m21 - m12) / s, s / 4, (m01 + m10) / s, (m02 + m20) / s),
        ((m02 - m20) / s, (m01 + m10) / s, s / 4, (m12 + m21) / s),
        ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, s / 4),
    ]
    for i, case in enumerate(cases):
        sel = k == i
        for j in range(4):
            q[..., j] = np.where(sel, case[j], q[..., j] if i else 0.0)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def matrix_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotations ``(..., 3, 3)`` from quaternions ``(..., 4)`` (w, x, y, z); normalises first."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty((*q.shape[:-1], 3, 3))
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


def pose_to_7(T: np.ndarray) -> np.ndarray:
    """``(..., 4, 4)`` -> ``(..., 7)``: translation, then quaternion w, x, y, z."""
    T = np.asarray(T)
    return np.concatenate([T[..., :3, 3], quat_from_matrix(T[..., :3, :3])], axis=-1)


def pose_from_7(p: np.ndarray) -> np.ndarray:
    """``(..., 7)`` -> ``(..., 4, 4)``; the inverse of :func:`pose_to_7`."""
    p = np.asarray(p, dtype=np.float64)
    T = np.zeros((*p.shape[:-1], 4, 4))
    T[..., :3, :3] = matrix_from_quat(p[..., 3:7])
    T[..., :3, 3] = p[..., :3]
    T[..., 3, 3] = 1.0
    return T


def rotation_about(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations ``(..., 3, 3)`` by ``angle (...)`` radians about unit ``axis (..., 3)``
    (Rodrigues)."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    angle = np.asarray(angle, dtype=np.float64)[..., None, None]
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    K = np.stack(
        [np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)],
        -2,
    )
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


def random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` rotations ``(n, 3, 3)`` drawn uniformly from SO(3) (uniform unit quaternions)."""
    q = rng.standard_normal((n, 4))
    return matrix_from_quat(q)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """OpenCV camera poses ``(..., 4, 4)`` at ``eye`` looking at ``target``, ``up`` kept up.

    +z points from eye to target, +y is down (opposite the part of ``up`` perpendicular to the
    view), +x right. Where ``up`` is (nearly) parallel to the view direction, the world +y, then
    +x, stands in for it so that every direction on the sphere gets a defined pose.
    """
    eye = np.asarray(eye, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    eye, target = np.broadcast_arrays(eye, target)
    z = target - eye
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    up = np.broadcast_to(np.asarray(up, dtype=np.float64), z.shape)
    x = np.cross(z, up)
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    for alt in (np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])):
        bad = n[..., 0] < 1e-6
        if not bad.any():
            break
        x = np.where(bad[..., None], np.cross(z, alt), x)
        n = np.linalg.norm(x, axis=-1, keepdims=True)
    x = x / n
    y = np.cross(z, x)
    T = np.zeros((*z.shape[:-1], 4, 4))
    T[..., :3, 0] = x
    T[..., :3, 1] = y
    T[..., :3, 2] = z
    T[..., :3, 3] = eye
    T[..., 3, 3] = 1.0
    return T
