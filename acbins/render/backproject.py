"""Pinhole geometry between pixels and OpenCV camera-frame points (metres, pixel centres).

Pixel ``(u, v)`` (column, row) has its centre at ``(u + 0.5, v + 0.5)``; depth is the distance
along the optical axis (camera +z), not the length of the ray. Acronym's render script omits the
half-pixel offset (its ``_to_pointcloud`` uses ``u - width / 2``); we do not.
"""

from __future__ import annotations

import numpy as np

from acbins.conventions import Intrinsics


def backproject(depth: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Camera-frame points ``(M, 3)`` float32 of the pixels with depth > 0, in row-major pixel
    order: ``x = (u + 0.5 - cx) z / fx``, ``y = (v + 0.5 - cy) z / fy``, ``z = depth``.

    ``depth`` is ``(H, W)`` metres, 0 (or non-finite) where nothing was hit.
    """
    depth = np.asarray(depth)
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise ValueError(
            f"depth has shape {depth.shape}, intrinsics say {(intrinsics.height, intrinsics.width)}"
        )
    flat = depth.reshape(-1)
    idx = np.flatnonzero(flat > 0)  # NaN compares False; inf is dropped below
    z = flat[idx].astype(np.float64)  # float64 arithmetic: one rounding, at the end
    finite = np.isfinite(z)
    if not finite.all():
        idx, z = idx[finite], z[finite]
    v, u = np.divmod(idx, intrinsics.width)
    out = np.empty((z.size, 3), dtype=np.float32)
    out[:, 0] = (u + (0.5 - intrinsics.cx)) * (z / intrinsics.fx)
    out[:, 1] = (v + (0.5 - intrinsics.cy)) * (z / intrinsics.fy)
    out[:, 2] = z
    return out


def project(points: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Continuous image coordinates ``(..., 2)`` (u, v) of camera-frame points ``(..., 3)``:
    ``u = fx x / z + cx``; pixel ``(i, j)`` covers ``[i, i + 1) x [j, j + 1)``. Points at or
    behind the camera (z <= 0) give non-finite or meaningless values; callers check z."""
    p = np.asarray(points, dtype=np.float64)
    z = p[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intrinsics.fx * p[..., 0] / z + intrinsics.cx
        v = intrinsics.fy * p[..., 1] / z + intrinsics.cy
    return np.stack([u, v], axis=-1)


def pixel_rays(
    intrinsics: Intrinsics, u0: int = 0, u1: int | None = None, v0: int = 0, v1: int | None = None
) -> np.ndarray:
    """Camera-frame ray directions ``(rows * cols, 3)`` float64 through the centres of the
    pixels ``u0 <= u < u1``, ``v0 <= v < v1`` (row-major), scaled so that z = 1: a hit at
    parameter ``t`` along the ray has depth ``t``."""
    u1 = intrinsics.width if u1 is None else u1
    v1 = intrinsics.height if v1 is None else v1
    u = (np.arange(u0, u1, dtype=np.float64) + (0.5 - intrinsics.cx)) / intrinsics.fx
    v = (np.arange(v0, v1, dtype=np.float64) + (0.5 - intrinsics.cy)) / intrinsics.fy
    rays = np.empty((v.size, u.size, 3))
    rays[..., 0] = u[None, :]
    rays[..., 1] = v[:, None]
    rays[..., 2] = 1.0
    return rays.reshape(-1, 3)
