"""One backend, one process: per-view medians of render, back-projection and FPS, as JSON lines.

Usage: python benchmarks/render_views.py BACKEND VIEWS MESH[,MESH...]
BACKEND is a name of acbins.render.backends or `acronym-reference` (a new pyrender renderer and
scene per view, as Acronym's render script does). Every backend sees the same meshes and the
same camera poses (seed 0). A GL platform is per process, hence one process per backend.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from acbins.conventions import DEFAULT_POINTS, Intrinsics
from acbins.render.backproject import backproject
from acbins.render.cameras import camera_poses_for_mesh
from acbins.render.sampling import sample_points
from benchmarks.meshes import mug


def main(backend: str, views: int, names: list[str]) -> None:
    K = Intrinsics.from_fov()
    if backend == "acronym-reference":
        from acbins.render.acronym_reference import AcronymReferenceRenderer, acronym_backproject

        renderer = AcronymReferenceRenderer("egl")
        yfov = 2 * np.arctan(K.height / (2 * K.fy))

        def bp(depth, k):
            return acronym_backproject(depth, yfov)
    else:
        from acbins.render.backends import make_renderer

        renderer = make_renderer(backend)
        bp = backproject
    for name in names:
        mesh = mug(name)
        poses = camera_poses_for_mesh(mesh, views, np.random.default_rng(0))
        rng = np.random.default_rng(0)
        renderer.depth(mesh, poses[0], K)  # per-mesh set-up (BVH, upload), not per view
        t_render, t_bp, t_fps = [], [], []
        for pose in poses:
            t0 = time.perf_counter()
            depth = renderer.depth(mesh, pose, K)
            t1 = time.perf_counter()
            pts = bp(depth, K)
            t2 = time.perf_counter()
            sample_points(pts, DEFAULT_POINTS, rng)
            t3 = time.perf_counter()
            t_render.append(t1 - t0)
            t_bp.append(t2 - t1)
            t_fps.append(t3 - t2)
        total = [a + b + c for a, b, c in zip(t_render, t_bp, t_fps, strict=True)]

        def med(x):
            return round(statistics.median(x) * 1e3, 2)

        print(json.dumps({
            "backend": backend, "mesh": name, "faces": len(mesh.faces), "views": views,
            "render_ms": med(t_render), "backproject_ms": med(t_bp), "fps_ms": med(t_fps),
            "total_ms": med(total),
        }), flush=True)
    if hasattr(renderer, "close"):
        renderer.close()


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3].split(","))
