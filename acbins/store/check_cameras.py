"""Checks of the cameras against the source's meshes: none may sit inside the object
(:mod:`acbins.store.validate`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from acbins.store.defects import (
    Defect,
    _listed,
)
from acbins.store.reader import Store


def _source_files(path: Path) -> dict[str, Path] | None:
    """Object id -> grasp file of the store's source folder (:meth:`Store.source_files`), or
    None when it is not there."""
    try:
        return Store(path).source_files()
    except (OSError, ValueError):  # SourceError is a ValueError
        return None


def _camera_defects(
    grasp_file: Path, camera_pose: np.ndarray, label: str, i: int
) -> list[Defect]:
    """Cameras of object ``i`` that sit inside its mesh (its views show the inside)."""
    from acbins.render.cameras import cameras_inside
    from acbins.sources.acronym import load_mesh

    try:
        mesh = load_mesh(grasp_file)
    except (OSError, ValueError) as e:
        return [Defect(f"views/camera_pose, object {label}", f"mesh not checked: {e}", i)]
    inside = np.flatnonzero(cameras_inside(mesh, camera_pose[:, :3, 3].astype(np.float64)))
    if inside.size == 0:
        return []
    return [
        Defect(
            f"views/camera_pose, object {label}",
            f"{inside.size} of {len(camera_pose)} cameras are inside the object's mesh (views "
            f"{_listed(inside)}): their points are of its inside",
            i,
        )
    ]
