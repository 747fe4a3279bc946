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


# Largest rigidity_error of a pose taken as rigid. Acronym's own transforms are rigid to ~1e-10;
# its older JSON files were written with fewer digits, so the tolerance is loose enough for those
# and tight enough to catch a scaled or sheared matrix.
RIGID_ATOL = 1e-4


def is_rigid(T: np.ndarray, atol: float = RIGID_ATOL) -> np.ndarray:
    """Boolean ``(...)``: finite, orthonormal rotation with det +1, bottom row ``[0,0,0,1]``."""
    return rigidity_error(T) <= atol


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` (w, x, y, z; w >= 0) of rotations ``(..., 3, 3)``.

    Shepperd's method in matrix form: ``S = 4 q q^T`` is linear in ``R``; its row with the
    largest diagonal entry is ``4 q_k q`` with ``q_k^2 >= 1/4``, so normalising that row gives
    ``q`` without cancellation, also for half-turns (w = 0).
    """
    R = np.asarray(R, dtype=np.float64)
    m00, m01, m02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    m10, m11, m12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    m20, m21, m22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    a, b, c = m21 - m12, m02 - m20, m10 - m01
    d, e, f = m01 + m10, m02 + m20, m12 + m21
    S = np.stack(
        [
            np.stack([1 + m00 + m11 + m22, a, b, c], -1),
            np.stack([a, 1 + m00 - m11 - m22, d, e], -1),
            np.stack([b, d, 1 - m00 + m11 - m22, f], -1),
            np.stack([c, e, f, 1 - m00 - m11 + m22], -1),
        ],
        -2,
    )
    k = np.argmax(np.diagonal(S, axis1=-2, axis2=-1), axis=-1)
    q = np.take_along_axis(S, k[..., None, None], axis=-2)[..., 0, :]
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


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products ``a * b`` of quaternions ``(..., 4)`` (w, x, y, z), broadcast: the
    rotation ``matrix_from_quat(a) @ matrix_from_quat(b)``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = (a[..., i] for i in range(4))
    bw, bx, by, bz = (b[..., i] for i in range(4))
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def relative_poses_7(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``(M, N, 7)``: ``pose_to_7(inverse(A)[:, None] @ B[None])`` for rigid ``A (M, 4, 4)`` and
    ``B (N, 4, 4)`` (translation, then quaternion w, x, y, z with w >= 0), computed as
    ``R_A^T (t_B - t_A)`` and ``conj(q_A) q_B``: M + N matrix-to-quaternion conversions
    instead of M * N (~20x faster for 100 x 1000). Equal to the matrix route to float64
    rounding for rotations that are orthonormal to float32 precision."""
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    qa = quat_from_matrix(A[:, :3, :3]) * np.array([1.0, -1.0, -1.0, -1.0])
    qb = quat_from_matrix(B[:, :3, :3])
    out = np.empty((len(A), len(B), 7))
    # row vector (t_B - t_A) times R_A is R_A^T (t_B - t_A)
    np.matmul(B[None, :, :3, 3] - A[:, None, :3, 3], A[:, :3, :3], out=out[..., :3])
    q = quat_multiply(qa[:, None], qb[None])
    out[..., 3:] = np.where(q[..., :1] < 0, -q, q)
    return out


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
