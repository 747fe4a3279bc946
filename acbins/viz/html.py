"""``acbins show ... --html FILE.html``: every view of one object as one self-contained HTML file.

The file needs no network and no other file: the data is embedded (little-endian float32 /
uint8 arrays in base64) and drawn by a small hand-written canvas renderer in the same file
(perspective camera starting at the view's camera, drag to orbit, wheel to zoom). It offers
the viewer's controls: view, grasps by success, colour by bin or success, one bin, a maximum
count, the point cloud on or off, and the grid of successful grasps per bin (click a cell to
show that bin). Everything is in the view's camera frame (OpenCV: x right, y down, z forward;
metres), built by :mod:`acbins.viz.scene`.

With the object's mesh (when ``acbins show`` can reach the store's source folder) the page
also draws it, shaded and half transparent, moved into each view's camera frame; a mesh of more
than :data:`MAX_MESH_FACES` faces is embedded as a vertex-clustered copy under the cap
(:func:`acbins.viz.decimate.cluster_decimate`), and the page says so, or why it has no mesh.

Grasps are stored as their 3x4 pose rows in a seeded random order per view, so "at most N" is
the first N that pass the filters, a random subset; the gripper wireframe's grasp-frame
points come from :func:`acbins.viz.scene.gripper_wireframes` of the identity. Size: about
``V * (12 N + 50 G)`` bytes before base64 (4/3): 8.3 MB for 100 views of 1024 points and 1000
grasps.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
from importlib import resources
from pathlib import Path

import numpy as np

from acbins import se3
from acbins.bins import BinSpec
from acbins.store.reader import Store
from acbins.viz import scene as S
from acbins.viz.show import bin_colors

TEMPLATE = "page.html"  # beside this module: the page, its style and its renderer
MAX_MESH_FACES = 20_000  # ~0.5 MB of base64 and a redraw the canvas keeps up with


def mesh_document(vertices: np.ndarray, faces: np.ndarray, source: str,
                  max_faces: int = MAX_MESH_FACES) -> dict:  # fmt: skip
    """The page's mesh: object-frame ``vertices (V, 3)`` (metres) and ``faces (F, 3)``,
    decimated under ``max_faces``, with the sentence the page shows about it."""
    from acbins.viz.decimate import cluster_decimate

    v, f, cells = cluster_decimate(vertices, faces, max_faces)
    n = len(np.asarray(faces).reshape(-1, 3))
    if len(f) == 0:
        return {"note": f"mesh of {source} not embedded: {n} faces, no copy under "
                        f"{max_faces} faces"}  # fmt: skip
    note = f"mesh: {len(f)} faces of {source}"
    if cells:
        note += f" (decimated from {n} faces to stay under {max_faces}: a {cells}-cell grid)"
    return {"note": note, "vertices": _b64(v, "f4"), "faces": _b64(f, "u4"),
            "n_faces": len(f)}  # fmt: skip


def _b64(a: np.ndarray, dtype: str) -> str:
    """``a`` as little-endian ``dtype`` bytes in base64 (JS typed arrays read little-endian)."""
    arr = np.ascontiguousarray(a, dtype=np.dtype(dtype).newbyteorder("<"))
    return base64.b64encode(arr.tobytes()).decode("ascii")


def scene_document(
    store: Store, index: int, spec: BinSpec, *, view: int = 0, max_grasps: int = 40,
    failed: bool = False, seed: int = 0, mesh=None, mesh_source: str = "",
) -> dict:  # fmt: skip
    """The JSON-able scene of every view of object ``index`` (see the module docstring);
    ``mesh`` (vertices and faces in the object frame: a ``trimesh.Trimesh``) is embedded, None
    says that the source mesh is unreachable; :class:`acbins.viz.scene.SceneError` when the
    object has no data."""
    info = S.object_infos_one(store, index)
    views = []
    for v in range(store.n_views):
        sc = S.view_scene(store, index, v, spec)
        order = np.random.default_rng([seed, index, v]).permutation(len(sc.poses))
        rows = sc.poses[order, :3, :].reshape(len(order), 12)
        views.append({
            "points": _b64(sc.points, "f4"),
            "n_points": len(sc.points),
            "poses": _b64(rows, "f4"),
            "flat": _b64(sc.flat[order], "u1" if spec.n_bins <= 256 else "u2"),
            "success": _b64(sc.success[order], "u1"),
            "n_grasps": len(order),
            "labels": sc.label_source,
            "to_camera": se3.inverse(sc.camera_pose)[:3, :].reshape(12).tolist(),
        })  # fmt: skip
    intr = store.attrs.intrinsics
    yfov = 2 * math.degrees(math.atan(intr.height / (2 * intr.fy)))
    wire = S.gripper_wireframes(np.eye(4)[None])[0]  # (4, 2, 3) grasp frame
    yaw_h, pitch_h = S.bin_headers(spec)

    def legend(by: str) -> list:
        return [[t, np.round(np.asarray(c) * 255).astype(int).tolist()]
                for t, c in S.legend_entries(by, spec)]  # fmt: skip

    return {
        "store": str(store.path),
        "object": {"index": info.index, "id": info.id, "category": info.category,
                   "split": info.split, "state": info.state, "failure": info.failure},
        "spec": {"name": spec.name, "ny": spec.ny, "np": spec.np,
                 "bin_names": [S.bin_name(spec, f) for f in range(spec.n_bins)],
                 "yaw_headers": yaw_h, "pitch_headers": pitch_h},
        "legend": {"bin": legend("bin"), "success": legend("success")},
        "bin_colours": np.round(bin_colors(spec) * 255).astype(int).tolist(),
        "good_rgb": np.round(S.GOOD_RGB * 255).astype(int).tolist(),
        "bad_rgb": np.round(S.BAD_RGB * 255).astype(int).tolist(),
        "wire": wire.reshape(-1, 3).tolist(),
        "flat_bytes": 1 if spec.n_bins <= 256 else 2,
        "yfov_deg": yfov,
        "start": {"view": int(view), "max": int(max_grasps),
                  "which": "all" if failed else "success"},
        "views": views,
        "mesh": (mesh_document(mesh.vertices, mesh.faces, mesh_source or info.id)
                 if mesh is not None else
                 {"note": "no mesh: the store's source mesh is not reachable from here"}),
    }  # fmt: skip


def embed_json(doc: dict) -> str:
    """``doc`` as JSON safe inside an HTML ``<script type="application/json">``: every ``<``,
    ``>`` and ``&`` written as its ``\\u`` escape (the same JSON), so no string of the data (an
    id holding ``<!--<script>`` or ``</script>``) can end the element or open another."""
    data = json.dumps(doc, separators=(",", ":"))
    return data.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def write_html(store: Store, index: int, spec: BinSpec, out: str | Path, **kwargs) -> Path:
    """Write the self-contained HTML of object ``index`` to ``out`` (keyword arguments as
    :func:`scene_document`; the caller has checked that ``out`` may be written); returns the
    path. Written to a temporary file and renamed: never a half-written page."""
    from acbins.outputs import atomic_write

    doc = scene_document(store, index, spec, **kwargs)
    title = html.escape(f"acbins: {doc['object']['id']} ({spec.name})")
    template = resources.files("acbins.viz").joinpath(TEMPLATE).read_text(encoding="utf-8")
    # one pass over the template: the data cannot introduce a placeholder of its own
    parts = {"@TITLE@": title, "@DATA@": embed_json(doc)}
    page = re.sub("@TITLE@|@DATA@", lambda m: parts[m.group()], template)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(out, lambda tmp: tmp.write_text(page, encoding="utf-8"))
