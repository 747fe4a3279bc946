"""Acronym-style source folders: ``<root>/grasps/*.h5`` (or the older ``*.json``) next to
``<root>/meshes/<Category>/<hash>.obj``.

A grasp file's ``object/file`` is relative to ``<root>`` (the folder that holds ``meshes/``).
Only paths are handled here; reading the files is :mod:`acbins.sources.acronym`'s job.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from acbins.errors import SourceError

GRASP_DIR = "grasps"
MESH_DIR = "meshes"
# Suffixes a grasp file may carry; only these are stripped to make an object id, because the
# id itself holds dots (Acronym's scale, e.g. ``Mug_<hash>_0.000268``).
GRASP_SUFFIXES = (".h5", ".hdf5", ".json")


def object_id(path: str | Path) -> str:
    """The object id of a grasp file: its file name without the ``.h5``/``.hdf5``/``.json``
    suffix (``Mug_<hash>_0.0002682457830986903``). A name without one of those suffixes is
    returned whole, so the scale's dots are never taken for a suffix."""
    name = Path(path).name
    for suffix in GRASP_SUFFIXES:
        if name.lower().endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)]
    return name


def list_grasp_files(root: str | Path) -> list[Path]:
    """The grasp files (``*.h5``, ``*.hdf5``, ``*.json``) in ``<root>/grasps``, sorted by file
    name so that every run sees the same order.

    Hidden files (``.name``, e.g. macOS ``._x.h5`` sidecars or unfinished temporary writes) are
    skipped; any other entry with a grasp suffix is listed, also a folder or a broken link (its
    object then fails with the reason). Raises :class:`SourceError` when ``root`` or
    ``root/grasps`` is missing or not a folder, when it holds no grasp file, or when two files
    give the same object id.
    """
    root = Path(root)
    if not root.exists():
        raise SourceError(root, "source folder does not exist")
    if not root.is_dir():
        raise SourceError(root, "source is not a folder")
    grasp_dir = root / GRASP_DIR
    if not grasp_dir.is_dir():
        raise SourceError(
            grasp_dir,
            f"no '{GRASP_DIR}/' folder in the source (expected {GRASP_DIR}/*.h5 and "
            f"{MESH_DIR}/<Category>/<hash>.obj under {root})",
        )
    files = sorted(
        (
            p
            for p in grasp_dir.iterdir()
            # not only regular files: a folder or a broken link named X.h5 is listed too, so
            # the plan records it as a failed object instead of skipping it silently
            if not p.name.startswith(".") and p.suffix.lower() in GRASP_SUFFIXES
        ),
        key=lambda p: p.name,
    )
    if not files:
        raise SourceError(grasp_dir, "no grasp files (*.h5, *.json) in the folder")
    seen: dict[str, Path] = {}
    for p in files:
        oid = object_id(p)
        if oid in seen:
            raise SourceError(
                grasp_dir, f"two grasp files give the object id {oid!r}: {seen[oid].name}, {p.name}"
            )
        seen[oid] = p
    return files


def sha256_file(path: str | Path, chunk_size: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes, read in ``chunk_size`` blocks (meshes can be large).
    Raises :class:`SourceError` when the file cannot be read."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            while block := fh.read(chunk_size):
                digest.update(block)
    except OSError as exc:
        raise SourceError(path, f"cannot read file to hash it ({exc.strerror or exc})") from exc
    return digest.hexdigest()
