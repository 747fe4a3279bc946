"""Where an object of a store comes from: its grasp file in the store's source folder and the
mesh that file names (the one lookup every caller uses: the evaluator's hard negatives,
``acbins evaluate``, the viewer, ``acbins validate`` and ``acbins select --judges``).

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

from acbins.errors import SourceError

if TYPE_CHECKING:
    import trimesh

    from acbins.store.reader import Store

# index -> the object's mesh in the object frame (scale applied), or None when unreachable
MeshLookup = Callable[[int], "trimesh.Trimesh | None"]


def source_files(store: Store) -> dict[str, Path]:
    """Object id -> grasp file of ``store``'s source folder. Raises :class:`SourceError` when
    the store records no single source folder, or the folder cannot be listed."""
    from acbins.sources.folder import list_grasp_files, object_id

    src = store.attrs.source
    if src is None:
        raise SourceError(store.path, "the store records no single source folder")
    return {object_id(p): p for p in list_grasp_files(src.path)}


def source_file(store: Store, index: int) -> Path | None:
    """The grasp file of object ``index`` in the store's source folder, None when the folder
    or the file is not there."""
    try:
        files = store.source_files()
    except (SourceError, OSError):
        return None
    return files.get(str(store.objects.id[index]))


def object_mesh(store: Store, index: int) -> trimesh.Trimesh | None:
    """Object ``index``'s mesh in the object frame (scale applied), found through its grasp
    file and checked against the recorded ``objects/mesh_sha256``; None when unreachable or
    changed."""
    from acbins.sources.acronym import load_mesh, read_grasp_file
    from acbins.sources.folder import sha256_file

    path = source_file(store, index)
    if path is None:
        return None
    want = str(store.objects.mesh_sha256[index])
    try:
        gf = read_grasp_file(path)
        if want and sha256_file(gf.mesh_path) != want:
            return None
        return load_mesh(gf)
    except (OSError, ValueError):
        return None
