"""A coarse copy of a triangle mesh for embedding in a page: vertex clustering, pure numpy.

Vertices are snapped to a cubic grid over the mesh's bounding box and every cell's vertices
merged into their mean; triangles whose corners fall into fewer than three cells vanish, and
duplicates are dropped. The grid is made coarser until the face count is under the cap. It
keeps the silhouette to about one cell (the box's longest side / cells) and is meant for a
picture, not for geometry (no manifoldness or normals kept).
"""

from __future__ import annotations

import numpy as np


def cluster_decimate(
    vertices: np.ndarray, faces: np.ndarray, max_faces: int, *, start_cells: int = 256
) -> tuple[np.ndarray, np.ndarray, int]:
    """``(vertices (V', 3), faces (F', 3), cells)`` of the mesh ``vertices (V, 3)``, ``faces
    (F, 3)`` with at most ``max_faces`` faces (same frame and units); ``cells`` is the grid's
    cells along the longest side (0: the mesh was already under the cap, returned as is)."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(f) <= max_faces:
        return v, f, 0
    lo = v.min(axis=0)
    side = max(float(np.ptp(v, axis=0).max()), 1e-12)
    cells = int(start_cells)
    while cells >= 2:
        key = np.floor((v - lo) / side * (cells - 1e-9)).astype(np.int64)
        uniq, cell_of = np.unique(key, axis=0, return_inverse=True)
        cell_of = cell_of.reshape(-1)
        nf = cell_of[f]
        ok = (nf[:, 0] != nf[:, 1]) & (nf[:, 1] != nf[:, 2]) & (nf[:, 0] != nf[:, 2])
        nf = nf[ok]
        # the same triangle (any rotation of its corners) once: sort for the key only
        _, first = np.unique(np.sort(nf, axis=1), axis=0, return_index=True)
        nf = nf[np.sort(first)]
        if len(nf) <= max_faces:
            sums = np.zeros((len(uniq), 3))
            np.add.at(sums, cell_of, v)
            mean = sums / np.bincount(cell_of, minlength=len(uniq))[:, None]
            used, new_f = np.unique(nf, return_inverse=True)
            return mean[used], new_f.reshape(-1, 3), cells
        cells = int(cells * 0.7)
    return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), 1
