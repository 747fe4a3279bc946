"""Depth images with pyrender 0.1.45 off-screen, on EGL or OSMesa (object frame, metres).

pyrender and PyOpenGL are imported lazily, when a renderer is created, and nothing here makes a
GL context at import time. ``PYOPENGL_PLATFORM`` must be set before OpenGL is first imported and
binds the whole process to one platform: :func:`import_pyrender` sets it, or refuses with
:class:`GLUnavailableError` if OpenGL was already imported for another platform. A worker makes
one renderer and reuses it (never fork after it exists).

Differences from stock pyrender, and why:

* No multisampling. pyrender's EGL path draws into a 4x MSAA framebuffer and blits it to a
  single-sampled one, which keeps sample 0: depth is then taken off the pixel centre (median
  error 0.2-0.35 mm measured here, REFERENCES.md). :func:`_single_sample_renderer` re-specifies
  the "multisample" renderbuffers with one sample, so every depth is the pixel-centre depth.
  OSMesa renders into its default (single-sampled) framebuffer anyway.
* Both faces of every triangle. pyrender's depth-only pass always culls back faces; a depth
  sensor sees both sides, and the raycast backend does too. The mesh is uploaded with each
  triangle twice, once per winding (culling then removes exactly one copy).
* Near and far planes fitted to the object per view (its bounding box in camera depth, with
  a margin; the near plane never closer than ``DEFAULT_ZNEAR``): a 24-bit depth buffer with
  Acronym's znear = 1 mm and no far plane quantises depth at 0.8 m in ~0.04 mm steps; fitted
  planes make the steps sub-micrometre.
* ``IntrinsicsCamera(fx, fy, cx, cy)``, posed at ``camera_pose @ OPENCV_TO_OPENGL``: the
  rasteriser samples pixel centres, so its depth matches :mod:`acbins.render.backproject`.
"""

from __future__ import annotations

import os
import sys
import weakref
from types import ModuleType
from typing import Any, Literal

import numpy as np
import trimesh

from acbins.conventions import (
    DEFAULT_HEIGHT,
    DEFAULT_WIDTH,
    DEFAULT_ZNEAR,
    OPENCV_TO_OPENGL,
    Intrinsics,
)

Platform = Literal["egl", "osmesa"]
PLATFORMS: tuple[str, ...] = ("egl", "osmesa")


class GLUnavailableError(RuntimeError):
    """No OpenGL context of the asked platform can be made in this process; says why."""


def import_pyrender(platform: Platform) -> ModuleType:
    """Import pyrender for ``platform`` ('egl' or 'osmesa'): sets ``PYOPENGL_PLATFORM`` first and
    aliases ``np.infty`` (removed in numpy 2, still used by pyrender 0.1.45's mesh bounds)."""
    if platform not in PLATFORMS:
        raise ValueError(f"platform must be one of {PLATFORMS}, got {platform!r}")
    current = os.environ.get("PYOPENGL_PLATFORM")
    if "OpenGL" in sys.modules and current != platform:
        raise GLUnavailableError(
            f"OpenGL is already imported in this process with PYOPENGL_PLATFORM={current!r}; "
            f"a process can use one GL platform only, so make the {platform!r} renderer in a "
            "fresh process"
        )
    os.environ["PYOPENGL_PLATFORM"] = platform
    if not hasattr(np, "infty"):
        setattr(np, "infty", np.inf)  # noqa: B010 (ruff's NPY201 would flag np.infty = ...)
    try:
        import pyrender
    except Exception as err:  # missing libEGL/libOSMesa, or a PyOpenGL without OSMesa
        raise GLUnavailableError(
            f"pyrender cannot be imported for {platform!r}: {type(err).__name__}: {err}"
        ) from err
    return pyrender


def _single_sample_renderer(pyrender: ModuleType) -> type:
    """A ``pyrender.Renderer`` whose off-screen framebuffers hold one sample per pixel."""
    from OpenGL import GL

    class SingleSampleRenderer(pyrender.Renderer):
        def _configure_main_framebuffer(self) -> None:
            super()._configure_main_framebuffer()
            # pyrender allocated 4 samples; give both "multisample" buffers one instead. The
            # blit into the resolve framebuffer is then an exact copy. Querying each frame is
            # cheap and survives framebuffer re-creation (GL may recycle the names).
            GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._main_db_ms)
            samples = GL.glGetRenderbufferParameteriv(
                GL.GL_RENDERBUFFER, GL.GL_RENDERBUFFER_SAMPLES
            )
            if int(np.asarray(samples).ravel()[0]) != 0:
                w, h = self._main_fb_dims
                for buf, fmt in (
                    (self._main_cb_ms, GL.GL_RGBA),
                    (self._main_db_ms, GL.GL_DEPTH_COMPONENT24),
                ):
                    GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, buf)
                    GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, fmt, w, h)
            GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, 0)

    return SingleSampleRenderer


def _make_offscreen(pyrender: ModuleType, width: int, height: int, multisample: bool) -> Any:
    """A ``pyrender.OffscreenRenderer``, single-sampled unless ``multisample`` (stock)."""
    if multisample:
        return pyrender.OffscreenRenderer(width, height)
    renderer_cls = _single_sample_renderer(pyrender)

    class SingleSampleOffscreenRenderer(pyrender.OffscreenRenderer):
        def _create(self) -> None:
            super()._create()
            # the stock Renderer made by _create holds no GL objects yet: swap it out
            self._renderer = renderer_cls(self.viewport_width, self.viewport_height)

    return SingleSampleOffscreenRenderer(width, height)


def depth_range(
    corners_cam_z: np.ndarray, znear_min: float = DEFAULT_ZNEAR
) -> tuple[float, float] | None:
    """``(znear, zfar)`` (m) holding camera depths ``corners_cam_z`` (the object's bounding-box
    corners) with a margin; None when the whole box lies closer than ``znear_min``."""
    zmin, zmax = float(np.min(corners_cam_z)), float(np.max(corners_cam_z))
    if zmax <= znear_min:
        return None
    margin = 0.01 * (zmax - zmin) + 1e-3
    return max(znear_min, zmin - margin), zmax + margin


class PyrenderRenderer:
    """pyrender depth renderer on EGL or OSMesa; create once per worker (and thread), reuse."""

    def __init__(
        self,
        platform: Platform = "egl",
        width: int = DEFAULT_WIDTH,
        height: int = DEFAULT_HEIGHT,
        multisample: bool = False,
        double_sided: bool = True,
    ) -> None:
        self.platform = platform
        self.name = f"pyrender-{platform}"
        self.multisample = multisample
        self.double_sided = double_sided
        self._pyrender = import_pyrender(platform)
        try:
            self._offscreen = _make_offscreen(self._pyrender, width, height, multisample)
        except Exception as err:
            raise GLUnavailableError(
                f"cannot create a {platform!r} OpenGL context: {type(err).__name__}: {err}"
            ) from err
        pr = self._pyrender
        self._scene = pr.Scene(bg_color=np.zeros(4), ambient_light=np.zeros(3))
        self._camera = pr.IntrinsicsCamera(1.0, 1.0, 0.0, 0.0, znear=DEFAULT_ZNEAR, zfar=1.0)
        self._camera_node = self._scene.add(self._camera, pose=np.eye(4))
        self._mesh_node: Any = None
        self._mesh_ref: weakref.ReferenceType | None = None
        self._mesh_key: int | None = None
        self._corners = np.zeros((8, 3))

    def _set_mesh(self, mesh: trimesh.Trimesh) -> None:
        key = hash(mesh)
        if self._mesh_ref is not None and self._mesh_ref() is mesh and self._mesh_key == key:
            return
        if len(mesh.faces) == 0:
            raise ValueError("mesh has no faces")
        pr = self._pyrender
        faces = np.asarray(mesh.faces, dtype=np.uint32)
        if self.double_sided:
            faces = np.concatenate([faces, faces[:, ::-1]])
        primitive = pr.Primitive(
            positions=np.asarray(mesh.vertices, dtype=np.float32),
            indices=faces,
            mode=pr.constants.GLTF.TRIANGLES,
            material=pr.MetallicRoughnessMaterial(),
        )
        if self._mesh_node is not None:
            self._scene.remove_node(self._mesh_node)  # the renderer frees its GL buffers
        self._mesh_node = self._scene.add(pr.Mesh([primitive]))
        self._mesh_ref, self._mesh_key = weakref.ref(mesh), key
        lo, hi = mesh.bounds
        self._corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )

    def depth(
        self, mesh: trimesh.Trimesh, camera_pose: np.ndarray, intrinsics: Intrinsics
    ) -> np.ndarray:
        """``(H, W)`` float32 depth (m, along the optical axis) of ``mesh`` (object frame) seen
        from ``camera_pose`` (OpenCV camera in the object frame); 0 where nothing is hit."""
        self._set_mesh(mesh)
        pose = np.asarray(camera_pose, dtype=np.float64)
        z = (self._corners - pose[:3, 3]) @ pose[:3, 2]
        planes = depth_range(z)
        if planes is None:
            return np.zeros((intrinsics.height, intrinsics.width), dtype=np.float32)
        cam = self._camera
        cam.fx, cam.fy, cam.cx, cam.cy = intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy
        cam.znear, cam.zfar = planes
        self._scene.set_pose(self._camera_node, pose @ OPENCV_TO_OPENGL)
        r = self._offscreen
        r.viewport_width, r.viewport_height = intrinsics.width, intrinsics.height
        depth = r.render(self._scene, flags=self._pyrender.RenderFlags.DEPTH_ONLY)
        return np.ascontiguousarray(depth, dtype=np.float32)

    def depth_samples(self) -> int | None:
        """Samples per pixel of the off-screen depth buffer pyrender draws into (0 means single
        sampled), or None where it draws into the context's default framebuffer (OSMesa) or
        has not drawn yet."""
        renderer = self._offscreen._renderer
        if not self._offscreen._platform.supports_framebuffers() or renderer._main_db_ms is None:
            return None
        from OpenGL import GL

        self._offscreen._platform.make_current()
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, renderer._main_db_ms)
        samples = GL.glGetRenderbufferParameteriv(GL.GL_RENDERBUFFER, GL.GL_RENDERBUFFER_SAMPLES)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, 0)
        return int(np.asarray(samples).ravel()[0])

    def close(self) -> None:
        """Free this renderer's GL objects and context (other renderers keep working)."""
        r, self._offscreen = self._offscreen, None
        if r is None:
            return
        if self.platform != "egl":
            r.delete()
            return
        # pyrender's delete() ends with eglTerminate on the display, which every EGL context of
        # the process shares: it would kill the other renderers. Destroy only our context.
        from OpenGL import EGL

        plat = r._platform
        plat.make_current()
        r._renderer.delete()
        EGL.eglMakeCurrent(
            plat._egl_display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, EGL.EGL_NO_CONTEXT
        )
        EGL.eglDestroyContext(plat._egl_display, plat._egl_context)
        r._renderer = r._platform = None  # its __del__ then has nothing left to free
