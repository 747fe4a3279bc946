"""Validation of what a reader found: transforms (shape, finite, rigid), labels, qualities,
scale, and ``object/file`` kept inside the source folder."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from acbins.errors import SourceError
from acbins.se3 import RIGID_ATOL, rigidity_error
from acbins.sources.acronym.layout import MESH_FILE_KEY, GraspFile, _Raw
from acbins.sources.folder import object_id


def _check_transforms(path: str | Path, key: str, T: np.ndarray, exc: type[Exception]) -> None:
    """Shape (G, 4, 4), finite, rigid; raises ``exc`` (SourceError or ValueError)."""

    def fail(reason: str):
        return SourceError(path, reason) if exc is SourceError else exc(f"{path}: {reason}")

    if T.dtype.kind not in "fiu":
        raise fail(f"'{key}' has dtype {T.dtype}, expected numbers")
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise fail(f"'{key}' has shape {T.shape}, expected (G, 4, 4)")
    G = T.shape[0]
    bad = ~np.isfinite(T).all(axis=(1, 2))
    if bad.any():
        raise fail(
            f"'{key}': {int(bad.sum())} of {G} transforms are not finite "
            f"(first at index {int(np.argmax(bad))})"
        )
    err = rigidity_error(T)
    bad = err > RIGID_ATOL
    if bad.any():
        first = int(np.argmax(bad))
        raise fail(
            f"'{key}': {int(bad.sum())} of {G} transforms are not rigid "
            f"(first at index {first}, error {err[first]:.3g} > {RIGID_ATOL:g})"
        )


def check_mesh_file(path: Path, mesh_file: str, root: Path) -> None:
    """Refuse (:class:`SourceError`, naming the grasp file ``path``) an ``object/file`` that
    leaves the source folder ``root``: an absolute path, one with a ``..`` part, or one that
    resolves (through symlinks) to a file outside ``root``. A source is data from elsewhere:
    it must not make acbins read, hash and record files the user never gave it."""
    how = None
    parts = mesh_file.replace("\\", "/").split("/")
    if os.path.isabs(mesh_file) or mesh_file.startswith("\\"):
        how = "is an absolute path"
    elif ".." in parts:
        how = "contains '..'"
    else:
        real = Path(os.path.realpath(root / mesh_file))
        if not real.is_relative_to(os.path.realpath(root)):
            how = f"resolves through a symlink to {real}"
    if how is not None:
        raise SourceError(
            path,
            f"'{MESH_FILE_KEY}' {mesh_file!r} {how}, outside the source folder {root}; refused "
            "(a mesh must be inside the source; --allow-outside-source allows it)",
        )


def _validate(path: Path, raw: _Raw, root: Path, allow_outside: bool = False) -> GraspFile:
    T = raw.transforms
    _check_transforms(path, raw.transforms_key, T, SourceError)
    G = T.shape[0]

    labels = raw.labels
    if labels.dtype.kind not in "biuf":
        raise SourceError(path, f"'{raw.labels_key}' has dtype {labels.dtype}, expected numbers")
    if labels.ndim != 1 or labels.shape[0] != G:
        raise SourceError(
            path,
            f"'{raw.labels_key}' has shape {labels.shape}, expected ({G},): "
            f"one label per transform",
        )
    odd = (labels != 0) & (labels != 1)
    if odd.any():
        first = int(np.argmax(odd))
        raise SourceError(
            path,
            f"'{raw.labels_key}' must be 0 or 1; {int(odd.sum())} labels are not "
            f"(first at index {first}: {labels[first].item()!r})",
        )
    for name, values in raw.qualities.items():
        if values.ndim < 1 or values.shape[0] != G:
            raise SourceError(
                path,
                f"'{raw.quality_key(name)}' has shape {values.shape}, expected ({G}, ...): "
                f"one value per transform",
            )

    if raw.scale.size != 1 or raw.scale.dtype.kind not in "fiu":
        raise SourceError(path, f"'{raw.scale_key}' must be one number, got {raw.scale!r}")
    scale = float(raw.scale.reshape(-1)[0])
    if not (np.isfinite(scale) and scale > 0):
        raise SourceError(path, f"'{raw.scale_key}' must be a finite number > 0, got {scale!r}")

    mesh_file = raw.mesh_file
    if not isinstance(mesh_file, str):
        one = isinstance(mesh_file, np.generic | np.ndarray) and np.size(mesh_file) == 1
        got = np.asarray(mesh_file).reshape(-1)[0].item() if one else mesh_file
        raise SourceError(
            path,
            f"'{MESH_FILE_KEY}' must be the mesh's path as text, got {type(got).__name__} "
            f"{got!r}",
        )
    if not mesh_file.strip():
        raise SourceError(path, f"'{MESH_FILE_KEY}' (the mesh file) is empty")
    if not allow_outside:
        check_mesh_file(path, mesh_file, root)

    oid = object_id(path)
    return GraspFile(
        path=path,
        id=oid,
        category=oid.split("_", 1)[0],
        mesh_file=mesh_file,
        # abspath, not resolve(): normalise without following symlinks the user set up
        mesh_path=Path(os.path.abspath(root / mesh_file)),
        scale=scale,
        transforms=np.ascontiguousarray(T, dtype=np.float64),
        success=labels == 1,
        qualities=raw.qualities,
        object_info=raw.object_info,
        gripper=raw.gripper,
        quality=raw.quality,
        judge_parameters=raw.judge_parameters,
    )
