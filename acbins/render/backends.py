"""The render stage's entry points: a renderer by name, and views end to end.

A :class:`Renderer` turns a mesh (object frame, metres) and an OpenCV ``camera_pose`` (the
camera in the object frame, ``p_obj = camera_pose @ p_cam``) into a ``(H, W)`` float32 depth
image (metres along the optical axis, 0 where nothing is hit). Make one per worker process with
:func:`make_renderer` and reuse it across views and meshes: each backend caches its per-mesh
setup while the same mesh is rendered again. GL backends must be made in the process (and
thread) that uses them, after any fork.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import trimesh

from acbins.conventions import DEFAULT_HEIGHT, DEFAULT_WIDTH, Intrinsics
from acbins.render.backproject import backproject
from acbins.render.sampling import sample_points

BACKENDS: tuple[str, ...] = ("raycast", "pyrender-egl", "pyrender-osmesa")
DEFAULT_BACKEND = "raycast"


@runtime_checkable
class Renderer(Protocol):
    """Off-screen depth renderer (see the module docstring for frames and units)."""

    name: str

    def depth(
        self, mesh: trimesh.Trimesh, camera_pose: np.ndarray, intrinsics: Intrinsics
    ) -> np.ndarray: ...

    def close(self) -> None: ...


def make_renderer(
    name: str = DEFAULT_BACKEND, width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT
) -> Renderer:
    """A renderer for backend ``name`` (one of :data:`BACKENDS`). ``width``/``height`` size the
    GL framebuffer up front (any intrinsics still work). GL backends raise
    :class:`acbins.render.gl.GLUnavailableError` when no context can be made."""
    if name == "raycast":
        from acbins.render.raycast import RaycastRenderer

        return RaycastRenderer()
    if name in ("pyrender-egl", "pyrender-osmesa"):
        from acbins.render.gl import PyrenderRenderer

        return PyrenderRenderer(name.removeprefix("pyrender-"), width, height)  # type: ignore[arg-type]
    raise ValueError(f"unknown render backend {name!r}; choose one of {', '.join(BACKENDS)}")


def render_view(
    renderer: Renderer,
    mesh: trimesh.Trimesh,
    camera_pose: np.ndarray,
    intrinsics: Intrinsics,
    n_points: int,
    rng: np.random.Generator | int | None,
) -> tuple[np.ndarray, int]:
    """One view end to end: depth, back-projection (pixel centres), farthest-point sampling.

    Returns ``(points (n_points, 3) float32, n_valid)``: camera-frame (OpenCV) points, zero past
    ``n_valid`` (fewer visible points than asked; 0 when the view misses the object).
    """
    depth = renderer.depth(mesh, camera_pose, intrinsics)
    return sample_points(backproject(depth, intrinsics), n_points, rng)


def render_views(
    renderer: Renderer,
    mesh: trimesh.Trimesh,
    camera_poses: np.ndarray,
    intrinsics: Intrinsics,
    n_points: int,
    rng: np.random.Generator | int | None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`render_view` for ``camera_poses (V, 4, 4)``: ``(points (V, n_points, 3) float32,
    n_valid (V,) int32)``. View ``i`` samples with the ``i``-th child of ``rng``
    (``Generator.spawn``), so each view's points do not depend on the others."""
    poses = np.asarray(camera_poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"camera_poses must be (V, 4, 4), got shape {poses.shape}")
    children = np.random.default_rng(rng).spawn(len(poses))
    points = np.zeros((len(poses), n_points, 3), dtype=np.float32)
    n_valid = np.zeros(len(poses), dtype=np.int32)
    # one view at a time: a renderer is a single GL context / ray scene, nothing to batch
    for i, (pose, child) in enumerate(zip(poses, children, strict=True)):
        points[i], n_valid[i] = render_view(renderer, mesh, pose, intrinsics, n_points, child)
    return points, n_valid
