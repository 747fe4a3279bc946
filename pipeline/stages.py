"""Stages 2 and 3, render and transform: pure functions of one object (arrays in, arrays out).

Frames and units (DESIGN.md, Conventions): the mesh and grasps are in the object frame (mesh
frame after ``object/scale``, metres); ``camera_pose`` is the OpenCV camera's pose in the object
frame; points and ``grasps7`` are in the camera frame.

Randomness: every stage draws from its own stream (``acbins.seeds.rng_for(stream,
object_seed)``), so camera poses do not change when only the grasp count does, and nothing
depends on which worker runs the object, in what order, or how often it was retried.

Precision: camera poses and grasp poses are rounded to float32 *before* they are used, so the
stored float32 ``camera_pose`` is exactly the pose the depth was rendered from, and
``views/grasps`` is computed (in float64) from exactly the stored ``camera_pose`` and
``grasps/pose``.

Grasp subset (``transform``): an object with at least G grasps keeps G distinct ones, drawn
without replacement in a seeded random order. One with fewer keeps *all* of them and repeats
them to fill G rows: every source grasp appears once before any appears twice (concatenated
seeded permutations), so each appears ``floor(G / n)`` or ``ceil(G / n)`` times. Arrays stay
dense (no padding rows for a loader to mask) and ``grasps/source_index`` records the source
row of every stored grasp, so duplicates are visible (``np.unique``) to whoever wants to
weigh or drop them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from acbins.conventions import Intrinsics
from acbins.errors import AcbinsError
from acbins.render.backends import Renderer, render_views
from acbins.render.cameras import (
    aim_point,
    camera_poses_for_mesh,
    cameras_inside,
    sample_camera_poses,
)
from acbins.se3 import relative_poses_7
from acbins.seeds import Stream, rng_for
from acbins.store.schema import RenderSettings
from acbins.store.writer import ObjectData

# Rounds of re-drawing the cameras that fell inside the mesh before the object fails.
CAMERA_REDRAWS = 10


class NothingVisibleError(AcbinsError):
    """No view of an object hit its mesh: every view would have 0 points."""


class CameraInsideError(NothingVisibleError):
    """Cameras of an object stay inside its mesh however often they are drawn again."""


@dataclass(frozen=True)
class RenderedViews:
    """One object's V views: ``camera_pose`` (V, 4, 4) float32 (OpenCV camera in the object
    frame), ``points`` (V, N, 3) float32 camera-frame points zero-padded past ``n_points``
    (V,) int32."""

    camera_pose: np.ndarray
    points: np.ndarray
    n_points: np.ndarray


@dataclass(frozen=True)
class GraspArrays:
    """One object's G stored grasps: ``pose`` (G, 4, 4) float32 object frame, ``success`` (G,)
    bool, ``source_index`` (G,) int32 row in the source file, and ``grasps7`` (V, G, 7) float32
    camera-frame grasps (translation, then quaternion w, x, y, z with w >= 0)."""

    pose: np.ndarray
    success: np.ndarray
    source_index: np.ndarray
    grasps7: np.ndarray


def intrinsics_of(settings: RenderSettings) -> Intrinsics:
    """The pinhole camera of the settings (square pixels, centred principal point)."""
    return Intrinsics.from_fov(settings.width, settings.height, settings.yfov_deg)


def as_float32_exact(a: np.ndarray) -> np.ndarray:
    """``a`` rounded to float32 and returned as float64: the values the store will hold."""
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def camera_poses(mesh: trimesh.Trimesh, settings: RenderSettings, object_seed: int) -> np.ndarray:
    """``(V, 4, 4)`` float64 (float32-exact) camera poses aimed at the centre of the mesh's
    bounding box, from the object's ``"cameras"`` stream (see :mod:`acbins.render.cameras`).

    A camera inside the mesh's solid (:func:`cameras_inside`) would "see" the inside of the
    object: it is drawn again (direction and distance, from the object's own
    ``"cameras-redraw"`` stream, so the run stays deterministic) up to
    :data:`CAMERA_REDRAWS` times; one still inside then fails the object
    (:class:`CameraInsideError`, naming how many and the distance range)."""
    target = aim_point(mesh)
    distance = tuple(settings.distance)
    rng = rng_for(Stream.CAMERAS, object_seed)
    poses = camera_poses_for_mesh(mesh, settings.views, rng, distance)
    poses = as_float32_exact(poses)
    eyes = poses[:, :3, 3]
    lo, hi = mesh.bounds
    if len(eyes) and ((eyes > lo) & (eyes < hi)).all():
        return poses  # all inside the box: render_object says why (object/scale, typically)
    inside = cameras_inside(mesh, eyes)
    if not inside.any():
        return poses
    rng = rng_for(Stream.CAMERAS_REDRAW, object_seed)
    for _ in range(CAMERA_REDRAWS):
        idx = np.flatnonzero(inside)
        poses[idx] = as_float32_exact(sample_camera_poses(target, idx.size, rng, distance))
        inside[idx] = cameras_inside(mesh, poses[idx, :3, 3])
        if not inside.any():
            return poses
    raise CameraInsideError(
        f"{int(inside.sum())} of {settings.views} cameras stay inside the mesh after "
        f"{CAMERA_REDRAWS} re-draws at {distance[0]}-{distance[1]} m from its centre (mesh "
        f"extent {np.round(mesh.extents, 6).tolist()} m): their views would show its inside; "
        "use a larger --distance"
    )


def render_object(
    mesh: trimesh.Trimesh, settings: RenderSettings, object_seed: int, renderer: Renderer
) -> RenderedViews:
    """Render ``settings.views`` depth images of ``mesh`` (object frame, metres), back-project
    the hit pixels (pixel centres) and farthest-point-sample ``settings.points`` of each.

    Raises :class:`NothingVisibleError` when no view sees the mesh (a view that misses while
    others hit is fine: it is stored with ``n_points`` 0), or when every camera is inside the
    mesh's bounding box (a mesh far larger than the camera distance, typically one whose
    ``object/scale`` was not applied: its "views" would be of its inside).
    """
    poses = camera_poses(mesh, settings, object_seed)
    lo, hi = mesh.bounds
    eyes = poses[:, :3, 3]
    if len(eyes) and ((eyes > lo) & (eyes < hi)).all():
        raise NothingVisibleError(
            f"no camera sees the mesh from outside: all {settings.views} cameras are inside its "
            f"bounding box (mesh extent {np.round(hi - lo, 6).tolist()} m, cameras "
            f"{settings.distance[0]}-{settings.distance[1]} m from its centre); is its "
            "object/scale right?"
        )
    points, n_points = render_views(
        renderer,
        mesh,
        poses,
        intrinsics_of(settings),
        settings.points,
        rng_for(Stream.POINTS, object_seed),
    )
    if not n_points.any():
        lo, hi = mesh.bounds
        size = float((hi - lo).max())
        hint = (
            "; it is smaller than a millimetre after object/scale: is the scale right?"
            if size < 1e-3
            else ""
        )
        raise NothingVisibleError(
            f"no view sees the mesh: all {settings.views} views have 0 points (mesh extent "
            f"{[float(f'{x:.3g}') for x in hi - lo]} m at {settings.distance[0]}-"
            f"{settings.distance[1]} m, {settings.width}x{settings.height} px, yfov "
            f"{settings.yfov_deg} deg){hint}"
        )
    return RenderedViews(poses.astype(np.float32), points, n_points.astype(np.int32))


def select_grasps(n_available: int, n_wanted: int, rng: np.random.Generator) -> np.ndarray:
    """``(n_wanted,)`` int64 rows out of ``n_available``: distinct rows in random order when
    there are enough, else every row once per round of seeded permutations, cut to
    ``n_wanted`` (see the module docstring)."""
    if n_available < 1:
        raise ValueError("an object needs at least one grasp")
    if n_wanted < 0:
        raise ValueError(f"n_wanted must be >= 0, got {n_wanted}")
    if n_available >= n_wanted:
        return rng.permutation(n_available)[:n_wanted]
    rounds = -(-n_wanted // n_available)
    return np.concatenate([rng.permutation(n_available) for _ in range(rounds)])[:n_wanted]


def camera_frame_grasps(camera_pose: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``(V, G, 7)`` float32: ``inv(camera_pose[v]) @ pose[g]`` as translation + quaternion
    (w, x, y, z; w >= 0), computed in float64 from ``camera_pose (V, 4, 4)`` and ``pose
    (G, 4, 4)``."""
    return relative_poses_7(camera_pose, pose).astype(np.float32)


def transform_grasps(
    transforms: np.ndarray,
    success: np.ndarray,
    camera_pose: np.ndarray,
    n_grasps: int,
    object_seed: int,
) -> GraspArrays:
    """Pick ``n_grasps`` of the source's ``transforms (n, 4, 4)`` / ``success (n,)`` (object
    frame) from the object's ``"grasps"`` stream and transform them into every camera of
    ``camera_pose (V, 4, 4)``."""
    T = np.asarray(transforms)
    s = np.asarray(success, dtype=bool)
    if T.ndim != 3 or T.shape[1:] != (4, 4) or s.shape != T.shape[:1]:
        raise ValueError(
            f"transforms (n, 4, 4) and success (n,) expected, got {T.shape} and {s.shape}"
        )
    idx = select_grasps(T.shape[0], n_grasps, rng_for(Stream.GRASPS, object_seed))
    pose = as_float32_exact(T[idx])
    return GraspArrays(
        pose=pose.astype(np.float32),
        success=s[idx],
        source_index=idx.astype(np.int32),
        grasps7=camera_frame_grasps(camera_pose, pose),
    )


def object_data(views: RenderedViews, grasps: GraspArrays) -> ObjectData:
    """One object's rendered views and transformed grasps as the store writes them."""
    return ObjectData(
        pose=grasps.pose, success=grasps.success, camera_pose=views.camera_pose,
        points=views.points, n_points=views.n_points, grasps7=grasps.grasps7,
        source_index=grasps.source_index,
    )  # fmt: skip
