"""Where an object of a store comes from: its grasp file in the store's source folder and the
mesh that file names (the one lookup every caller uses, through
:meth:`acbins.store.reader.Store.source_files`, :meth:`~acbins.store.reader.Store.source_file`
and :meth:`~acbins.store.reader.Store.mesh`: the evaluator's hard negatives, ``acbins
evaluate``, the viewer, ``acbins validate`` and ``acbins select --judges``), and the physical
properties that file gives (:meth:`~acbins.store.reader.Store.object_info`: what the physics
judge of ``acbins synth --judge physics``, of the hard negatives and of ``acbins evaluate --judge
physics`` simulates with).

The store records each object's id and mesh hash, and its source folder
(``attrs.source.path``, an Acronym-style folder). The grasp file of object id X is the one
:func:`acbins.sources.folder.list_grasp_files` lists as X (``grasps/X.h5``, ``.hdf5`` or
``.json``), as the render planned it; its mesh is loaded with the file's scale (object frame,
metres) and checked against ``objects/mesh_sha256``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import trimesh

# index -> the object's mesh in the object frame (scale applied), or None when unreachable
MeshLookup = Callable[[int], "trimesh.Trimesh | None"]


def source_files(source: str | Path) -> dict[str, Path]:
    """Object id -> grasp file of the source folder ``source``. Raises
    :class:`~acbins.errors.SourceError` when the folder cannot be listed."""
    from acbins.sources.folder import list_grasp_files, object_id

    return {object_id(p): p for p in list_grasp_files(source)}


def checked_mesh(grasp_file: Path, mesh_sha256: str) -> trimesh.Trimesh | None:
    """The mesh ``grasp_file`` names, in the object frame (scale applied), when its SHA-256 is
    ``mesh_sha256`` (any, when that is empty); None when unreadable or changed."""
    from acbins.sources.acronym import load_mesh, read_grasp_file
    from acbins.sources.folder import sha256_file

    try:
        gf = read_grasp_file(grasp_file)
        if mesh_sha256 and sha256_file(gf.mesh_path) != mesh_sha256:
            return None
        return load_mesh(gf)
    except (OSError, ValueError):
        return None


def object_info(grasp_file: Path) -> dict | None:
    """The ``object/`` group of ``grasp_file`` (Acronym's ``mass``, ``com``, ``inertia``,
    ``density``, ``friction``; SI units, object frame); None when the file gives none or cannot
    be read."""
    from acbins.sources.acronym import read_grasp_file

    try:
        return dict(read_grasp_file(grasp_file).object_info) or None
    except (OSError, ValueError):
        return None
