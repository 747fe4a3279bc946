"""Depth images by ray casting with Embree (``embreex``), no OpenGL.

One ray per pixel centre, only for the pixels inside the object's projected bounding rectangle
(its bounding box's 8 corners projected). Rays are
``R @ ((u + 0.5 - cx) / fx, (v + 0.5 - cy) / fy, 1)`` from the camera centre in the object frame,
so Embree's hit parameter is the depth along the optical axis itself. Both sides of every
triangle are hit (as a depth sensor sees them); the scene is built in robust mode so rays do not
slip through shared edges. The per-mesh setup (BVH, box) is cached and reused while the same,
unmodified mesh is rendered again.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
from embreex import mesh_construction, rtcore, rtcore_scene

from acbins.conventions import Intrinsics
from acbins.render.backproject import pixel_rays

# embreex reports a miss as the initial tfar, 1e37
_MISS = 1e36
# Camera-frame z below which a box corner counts as at/behind the camera: the projected
# rectangle is then unbounded and every pixel gets a ray.
_MIN_Z = 1e-6


@dataclass
class _Prepared:
    ref: weakref.ReferenceType
    key: int
    scene: Any
    corners: np.ndarray  # (8, 3) object-frame box corners: their projection bounds the mesh's


def box_corners(bounds: np.ndarray) -> np.ndarray:
    """The 8 corners ``(8, 3)`` of axis-aligned ``bounds (2, 3)``: their projections bound the
    projection of anything inside the box, from any camera in front of it. (A convex hull is
    tighter but costs ~0.5 s for a 40k-vertex sphere; the extra rays only miss, ~0.04 us each.)"""
    lo, hi = np.asarray(bounds, dtype=np.float64)
    xs, ys, zs = zip(lo, hi, strict=True)
    return np.array([[x, y, z] for x in xs for y in ys for z in zs])


def pixel_window(
    points_cam: np.ndarray, intrinsics: Intrinsics
) -> tuple[int, int, int, int] | None:
    """Pixel window ``(u0, u1, v0, v1)`` (half-open) holding every pixel whose centre can see
    the points ``(K, 3)`` (camera frame) or their convex hull; None when all lie behind the
    camera or the window misses the image. Straddling the camera plane gives the whole image."""
    w, h = intrinsics.width, intrinsics.height
    z = points_cam[:, 2]
    if z.max() <= _MIN_Z:
        return None
    if z.min() <= _MIN_Z:
        return 0, w, 0, h
    u = intrinsics.fx * points_cam[:, 0] / z + intrinsics.cx
    v = intrinsics.fy * points_cam[:, 1] / z + intrinsics.cy
    # pixel i's centre is at i + 0.5; one pixel of slack either side absorbs rounding
    u0 = max(int(np.floor(u.min() - 0.5)) - 1, 0)
    u1 = min(int(np.ceil(u.max() - 0.5)) + 2, w)
    v0 = max(int(np.floor(v.min() - 0.5)) - 1, 0)
    v1 = min(int(np.ceil(v.max() - 0.5)) + 2, h)
    if u0 >= u1 or v0 >= v1:
        return None
    return u0, u1, v0, v1


class RaycastRenderer:
    """Embree depth renderer; create once per worker, reuse across views and meshes."""

    name = "raycast"

    def __init__(self) -> None:
        # one Embree device (and its thread pool) for every scene this renderer builds
        self._device = rtcore.EmbreeDevice()
        self._prepared: _Prepared | None = None

    def _prepare(self, mesh: trimesh.Trimesh) -> _Prepared:
        p = self._prepared
        # trimesh's hash follows in-place edits of vertices/faces and is cached between them
        key = hash(mesh)
        if p is not None and p.ref() is mesh and p.key == key:
            return p
        if len(mesh.faces) == 0:
            raise ValueError("mesh has no faces")
        scene = rtcore_scene.EmbreeScene(device=self._device, robust=True)
        mesh_construction.TriangleMesh(
            scene,
            np.ascontiguousarray(mesh.vertices, dtype=np.float32),
            np.ascontiguousarray(mesh.faces, dtype=np.int32),
        )
        p = _Prepared(weakref.ref(mesh), key, scene, box_corners(mesh.bounds))
        self._prepared = p
        return p

    def depth(
        self, mesh: trimesh.Trimesh, camera_pose: np.ndarray, intrinsics: Intrinsics
    ) -> np.ndarray:
        """``(H, W)`` float32 depth (m, along the optical axis) of ``mesh`` (object frame) seen
        from ``camera_pose`` (OpenCV camera in the object frame); 0 where no surface is hit."""
        prep = self._prepare(mesh)
        pose = np.asarray(camera_pose, dtype=np.float64)
        R, t = pose[:3, :3], pose[:3, 3]
        out = np.zeros((intrinsics.height, intrinsics.width), dtype=np.float32)
        window = pixel_window((prep.corners - t) @ R, intrinsics)
        if window is None:
            return out
        u0, u1, v0, v1 = window
        dirs = (pixel_rays(intrinsics, u0, u1, v0, v1) @ R.T).astype(np.float32)
        origins = np.broadcast_to(t.astype(np.float32), dirs.shape)
        tfar = prep.scene.run(np.ascontiguousarray(origins), dirs, query="DISTANCE")
        tfar = np.asarray(tfar, dtype=np.float32).reshape(v1 - v0, u1 - u0)
        out[v0:v1, u0:u1] = np.where(tfar < _MISS, tfar, 0.0)
        return out

    def close(self) -> None:
        """Drop the cached scene (Embree frees it with the last reference)."""
        self._prepared = None
