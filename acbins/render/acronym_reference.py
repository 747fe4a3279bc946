"""Acronym's way of rendering an observation, for benchmarks only (not a pipeline backend).

What NVlabs/acronym ``scripts/acronym_render_observations.py`` does per observation, rewritten
here: a new ``pyrender.OffscreenRenderer`` and a new scene (mesh with ``smooth=False``) for
every view, ``PerspectiveCamera(yfov=pi/6, aspectRatio=1, znear=0.001)`` with no far plane, a
spot light at the camera, a colour+depth render, then a second render of the target object
alone for its segmentation mask, all with pyrender's defaults (4x MSAA on EGL). Its
back-projection omits the half-pixel offset; :func:`acronym_backproject` reproduces that so
the benchmark times the same work. Run it in a process of its own: deleting a stock EGL
renderer terminates the EGL display that every EGL context of the process shares.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import trimesh

from acbins.conventions import DEFAULT_ZNEAR, OPENCV_TO_OPENGL, Intrinsics
from acbins.render.gl import GLUnavailableError, Platform, import_pyrender


class AcronymReferenceRenderer:
    """Acronym-style renderer: everything is created anew per view (slow by design)."""

    def __init__(self, platform: Platform = "egl") -> None:
        self.platform = platform
        self.name = f"acronym-reference-{platform}"
        self._pyrender: Any = import_pyrender(platform)

    def depth(
        self, mesh: trimesh.Trimesh, camera_pose: np.ndarray, intrinsics: Intrinsics
    ) -> np.ndarray:
        """``(H, W)`` float32 depth (m) of ``mesh`` seen from the OpenCV ``camera_pose``."""
        pr = self._pyrender
        yfov = 2.0 * math.atan(intrinsics.height / (2.0 * intrinsics.fy))
        camera = pr.PerspectiveCamera(
            yfov=yfov, aspectRatio=intrinsics.width / intrinsics.height, znear=DEFAULT_ZNEAR
        )
        try:
            renderer = pr.OffscreenRenderer(intrinsics.width, intrinsics.height)
        except Exception as err:
            raise GLUnavailableError(f"cannot create a {self.platform!r} context: {err}") from err
        try:
            gl_pose = np.asarray(camera_pose, dtype=np.float64) @ OPENCV_TO_OPENGL
            scene = pr.Scene()
            scene.add(pr.Mesh.from_trimesh(mesh, smooth=False), name="obj0")
            scene.add(camera, pose=gl_pose, name="camera")
            light = pr.SpotLight(
                color=np.ones(4), intensity=3.0, innerConeAngle=np.pi / 16, outerConeAngle=np.pi / 6
            )
            scene.add(light, pose=gl_pose, name="light")
            _, depth = renderer.render(scene)
            # the script's segmentation pass: hide everything, show the target, render again
            for node in scene.mesh_nodes:
                node.mesh.is_visible = node.name == "obj0"
            _, object_depth = renderer.render(scene)
            _segmentation = (np.abs(object_depth - depth) < 1e-6) & (np.abs(depth) > 0)
        finally:
            renderer.delete()
        return np.asarray(depth, dtype=np.float32)

    def close(self) -> None:
        """Nothing is kept between views."""


def acronym_backproject(depth: np.ndarray, yfov: float) -> np.ndarray:
    """Acronym's back-projection ``(M, 3)`` float32, for timing: square image assumed, pixel
    corners instead of centres (``(u - W/2) / W``), so points are shifted by half a pixel."""
    f = 0.5 / math.tan(yfov * 0.5)
    h, w = depth.shape
    v, u = np.nonzero(depth > 0)
    z = depth[v, u]
    x = (u.astype(np.float32) - w * 0.5) / w * z / f
    y = (v.astype(np.float32) - h * 0.5) / h * z / f
    return np.stack([x, y, z], axis=1).astype(np.float32)
