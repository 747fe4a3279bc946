"""Camera poses that look at an object from all around it (object frame, metres, OpenCV axes).

``camera_pose`` is the camera's pose in the object frame, ``p_obj = camera_pose @ p_cam``
(see :mod:`acbins.conventions`). Every pose aims its optical axis (+z) at the centre of the
scaled mesh's axis-aligned bounding box, from a distance drawn uniformly from
:data:`~acbins.conventions.DEFAULT_DISTANCE`, with the image's up direction following the
object's +z wherever that is defined (:func:`acbins.se3.look_at`).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import trimesh

from acbins.conventions import DEFAULT_DISTANCE
from acbins.se3 import look_at, random_rotations

Spread = Literal["fibonacci", "uniform"]
SPREADS: tuple[str, ...] = ("fibonacci", "uniform")
OBJECT_UP = np.array([0.0, 0.0, 1.0])

_GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))


def aim_point(mesh_or_bounds: trimesh.Trimesh | np.ndarray) -> np.ndarray:
    """Centre ``(3,)`` of the axis-aligned bounding box of a mesh (or of ``(2, 3)`` bounds), in
    the object frame. Defined for every mesh, watertight or not (DESIGN.md, Conventions)."""
    bounds = (
        mesh_or_bounds.bounds
        if isinstance(mesh_or_bounds, trimesh.Trimesh)
        else np.asarray(mesh_or_bounds, dtype=np.float64)
    )
    if bounds.shape != (2, 3) or not np.isfinite(bounds).all():
        raise ValueError(f"bounds must be a finite (2, 3) array, got shape {bounds.shape}")
    return (bounds[0] + bounds[1]) / 2.0


def view_directions(
    n_views: int, rng: np.random.Generator | int | None, spread: Spread = "fibonacci"
) -> np.ndarray:
    """``(n_views, 3)`` unit vectors from the aim point towards the cameras.

    ``"fibonacci"`` (default): a spherical Fibonacci lattice turned by one uniformly random
    rotation, so that every part of the sphere is visited evenly even for a few views, and the
    set is still random (rotation-invariant in distribution). ``"uniform"``: independent
    uniform directions.
    """
    if n_views < 0:
        raise ValueError(f"n_views must be >= 0, got {n_views}")
    rng = np.random.default_rng(rng)
    if spread == "uniform":
        d = rng.standard_normal((n_views, 3))
        # a zero draw has probability 0, but keep the division safe anyway
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
        return d
    if spread != "fibonacci":
        raise ValueError(f"spread must be one of {SPREADS}, got {spread!r}")
    i = np.arange(n_views, dtype=np.float64)
    z = 1.0 - (2.0 * i + 1.0) / max(n_views, 1)
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, 1.0))
    phi = i * _GOLDEN_ANGLE
    d = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    return d @ random_rotations(rng, 1)[0].T


def sample_camera_poses(
    target: np.ndarray,
    n_views: int,
    rng: np.random.Generator | int | None,
    distance: tuple[float, float] = DEFAULT_DISTANCE,
    spread: Spread = "fibonacci",
    up: np.ndarray = OBJECT_UP,
) -> np.ndarray:
    """``(n_views, 4, 4)`` float64 OpenCV camera poses in the object frame looking at
    ``target`` (m) from distances drawn from ``U(*distance)`` (m), up following ``up``.

    Seeded: the same ``rng`` state gives the same poses. Directions come from
    :func:`view_directions`, distances are drawn after them.
    """
    lo, hi = float(distance[0]), float(distance[1])
    if not 0.0 < lo <= hi:
        raise ValueError(f"distance range must satisfy 0 < low <= high, got {distance}")
    target = np.asarray(target, dtype=np.float64)
    if target.shape != (3,):
        raise ValueError(f"target must have shape (3,), got {target.shape}")
    rng = np.random.default_rng(rng)
    directions = view_directions(n_views, rng, spread)
    dist = rng.uniform(lo, hi, size=n_views)
    eyes = target + directions * dist[:, None]
    return look_at(eyes, target, up)


def camera_poses_for_mesh(
    mesh: trimesh.Trimesh,
    n_views: int,
    rng: np.random.Generator | int | None,
    distance: tuple[float, float] = DEFAULT_DISTANCE,
    spread: Spread = "fibonacci",
) -> np.ndarray:
    """:func:`sample_camera_poses` aimed at the centre of ``mesh``'s bounding box (object frame;
    the mesh must already carry ``object/scale``)."""
    return sample_camera_poses(aim_point(mesh), n_views, rng, distance, spread)


# Directions of the rays :func:`cameras_inside` casts from each camera: the 6 axes and the 8
# cube diagonals (fixed, so the answer is deterministic).
_PROBE = np.concatenate(
    [np.eye(3), -np.eye(3), np.array(np.meshgrid(*[[-1.0, 1.0]] * 3)).reshape(3, -1).T]
)
PROBE_DIRECTIONS = _PROBE / np.linalg.norm(_PROBE, axis=1, keepdims=True)


def cameras_inside(mesh: trimesh.Trimesh, eyes: np.ndarray) -> np.ndarray:
    """``(E,)`` bool: which camera positions ``eyes`` (E, 3) (object frame, m) are inside the
    mesh's solid. A point is inside when every one of 14 rays from it (axes and diagonals) hits
    the mesh and leaves through a back face (the first face hit faces away from the point): from
    outside, some ray escapes or meets a front face first. Works for meshes that are not
    watertight too (a gap a ray passes through counts as outside)."""
    eyes = np.asarray(eyes, dtype=np.float64).reshape(-1, 3)
    if eyes.size == 0:
        return np.zeros(0, dtype=bool)
    lo, hi = mesh.bounds
    out = np.zeros(len(eyes), dtype=bool)
    boxed = np.flatnonzero(((eyes >= lo) & (eyes <= hi)).all(axis=1))  # outside the box: out
    if boxed.size == 0:
        return out
    d = PROBE_DIRECTIONS
    origins = np.repeat(eyes[boxed], len(d), axis=0)
    dirs = np.tile(d, (len(boxed), 1))
    tri = mesh.ray.intersects_first(origins, dirs)
    hit = tri >= 0
    back = np.zeros(len(tri), dtype=bool)
    back[hit] = (mesh.face_normals[tri[hit]] * dirs[hit]).sum(axis=1) > 0
    out[boxed] = back.reshape(len(boxed), len(d)).all(axis=1)
    return out
