"""The side-facing depth camera of a picking scene and the segmentation of its cloud.

The camera (:class:`acbins.pick.scene.CameraParams`: the store's 400 x 400 pixels and 30
degrees vertical field of view by default, so that the models see clouds like their training
ones, with optional Gaussian depth noise) ray-casts the whole scene, the object and the support
boxes in one mesh (:class:`acbins.render.raycast.RaycastRenderer`). The support is then removed
the way a real system removes what it knows: points within ``plane_tol`` of the support plane
(``z = 0``) or below it, and points within ``box_tol`` of any known box of the scene. The object's
mesh is never consulted: what is left is what the camera saw that is not support.
Frames: the camera's OpenCV frame (``scene.camera_pose``, camera in the world), metres.
"""

from __future__ import annotations

import numpy as np
import trimesh

from acbins.conventions import Intrinsics
from acbins.pick.scene import PickScene, box_arrays
from acbins.render.backproject import backproject

PLANE_TOL = 0.005  # m above the support plane still taken for the plane (a RANSAC band)
BOX_TOL = 0.005  # m from a known box still taken for the box


def scene_mesh(object_mesh: trimesh.Trimesh, scene: PickScene) -> trimesh.Trimesh:
    """The object (moved to its world pose) and every support box, as one world-frame mesh."""
    parts = [object_mesh.copy().apply_transform(scene.object_pose)]
    for b in scene.boxes:
        T = np.eye(4)
        T[:3, 3] = b.centre
        parts.append(trimesh.creation.box(b.extents, T))
    return trimesh.util.concatenate(parts)


def intrinsics_of(scene: PickScene) -> Intrinsics:
    c = scene.params.get("camera", {})
    return Intrinsics.from_fov(int(c.get("width", 400)), int(c.get("height", 400)),
                               float(c.get("yfov_deg", 30.0)))


def render_cloud(object_mesh: trimesh.Trimesh, scene: PickScene, renderer,
                 rng: np.random.Generator | None = None) -> np.ndarray:
    """Camera-frame points ``(M, 3)`` float64 of everything the camera sees (object and
    support), with the scene's depth noise drawn from ``rng``."""
    K = intrinsics_of(scene)
    depth = renderer.depth(scene_mesh(object_mesh, scene), scene.camera_pose, K)
    sigma = float(scene.params.get("camera", {}).get("depth_noise", 0.0))
    if sigma > 0:
        rng = rng or np.random.default_rng(0)
        hit = depth > 0
        depth = depth.astype(np.float64)
        depth[hit] += rng.normal(0.0, sigma, int(hit.sum()))
    return backproject(depth, K).astype(np.float64)


def segment(points_cam: np.ndarray, scene: PickScene, plane_tol: float = PLANE_TOL,
            box_tol: float = BOX_TOL) -> np.ndarray:
    """Which camera-frame points are not support (bool ``(M,)``): above the support plane by
    more than ``plane_tol`` and farther than ``box_tol`` from every known box."""
    cam = np.asarray(scene.camera_pose, float)
    p = points_cam @ cam[:3, :3].T + cam[:3, 3]
    keep = p[:, 2] > plane_tol
    c, h = box_arrays(scene.boxes)
    for ci, hi in zip(c, h, strict=True):
        outside = np.abs(p - ci) - hi  # per-axis distance outside the box (negative inside)
        dist = np.linalg.norm(np.maximum(outside, 0.0), axis=1)
        keep &= dist > box_tol
    return keep


def object_cloud(object_mesh: trimesh.Trimesh, scene: PickScene, renderer,
                 rng: np.random.Generator | None = None) -> np.ndarray:
    """The segmented object cloud ``(M, 3)`` in the camera frame."""
    pts = render_cloud(object_mesh, scene, renderer, rng)
    return pts[segment(pts, scene)]


__all__ = ["BOX_TOL", "PLANE_TOL", "object_cloud", "render_cloud", "scene_mesh", "segment"]
