"""Is what a done-record promises still on disk? Cheap checks of a store's files, and reads that
turn a corrupt chunk into an error naming its file.

Three levels, from cheapest to dearest:

* :func:`missing_arrays` - every array of the store has its ``zarr.json`` (one ``stat`` each).
  A deleted array metadata file would otherwise make a resumed render skip every object and
  ``stats`` see nothing wrong.
* :func:`check_files` with ``deep=False`` - the shard files a done-record lists
  (:attr:`DoneRecord.files`, format 1.3: each file's size and the crc32c of its bytes) are
  there with that size: one ``stat`` per file, so a resume checks every done object.
* :func:`check_files` with ``deep=True`` - also the crc32c of every file's bytes (a read,
  no decoding: ~2 ms for an object of 3.6 MB). A resumed render runs it on the objects whose
  records are newest (the ones a power cut can have left without their data), and
  ``acbins validate`` decodes everything anyway.

Every chunk read also checks its own crc32c (format 1.3), in :mod:`acbins.store.shards` and in
zarr's ``crc32c`` codec; :func:`read_rows` makes zarr's bare ``ValueError`` an error that names
the shard file.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import google_crc32c
import numpy as np

from acbins.store import layout
from acbins.store.errors import StoreError
from acbins.store.schema import DoneRecord

BLOCK = 1 << 20  # bytes read at a time for a file's crc32c


def shard_file(root: Path, name: str, index: int, ndim: int) -> Path:
    """The file of object ``index``'s shard of array ``name`` (``ndim`` axes): acbins' arrays
    have one object a shard, so its grid coordinates are ``(index, 0, ...)``."""
    return root / name / "c" / "/".join([str(int(index))] + ["0"] * (ndim - 1))


def file_crc32c(path: Path) -> int:
    """crc32c of the file's bytes (read in blocks)."""
    crc = 0
    with open(path, "rb") as f:
        while block := f.read(BLOCK):
            crc = google_crc32c.extend(crc, block)
    return int(crc)


def digest_files(paths: dict[str, Path]) -> dict[str, tuple[int, int]]:
    """``{array name: (bytes, crc32c)}`` of the files that exist (zarr writes no shard that
    holds only the fill value, so a missing file is recorded by its absence)."""
    out = {}
    for name, p in paths.items():
        try:
            out[name] = (p.stat().st_size, file_crc32c(p))
        except FileNotFoundError:
            continue
    return out


def fsync_paths(paths: Iterable[Path]) -> None:
    """fsync each existing file and then each distinct folder holding one, so the data (and
    the new names) are on disk before what is written next (the done-record)."""
    dirs: dict[Path, None] = {}
    for p in paths:
        try:
            fd = os.open(p, os.O_RDONLY)
        except FileNotFoundError:
            continue
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        dirs[p.parent] = None
    for d in dirs:
        fd = os.open(d, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def missing_arrays(root: Path, names: Iterable[str]) -> list[str]:
    """The arrays among ``names`` whose ``zarr.json`` is gone."""
    return [n for n in names if not (root / n / "zarr.json").is_file()]


def check_files(root: Path, record: DoneRecord, *, deep: bool = False) -> str | None:
    """What is wrong with the files object ``record.index``'s done-record lists, or None (also
    None for a record of a format before 1.3, which lists no files). ``deep``: compare each
    file's crc32c too, not only its size."""
    files = record.files
    if not files:
        return None
    for name, (size, crc) in sorted(files.items()):
        p = shard_file(root, name, record.index, _ndim(root, name))
        try:
            have = p.stat().st_size
        except FileNotFoundError:
            return f"{name}: shard file {p} is missing"
        if have != size:
            return f"{name}: shard file {p} has {have} bytes, its done-record says {size}"
        if deep and file_crc32c(p) != crc:
            return f"{name}: shard file {p} differs from what was written (crc32c)"
    return None


# axes of each data array (one object a shard: its shard file is c/<index>/0/...)
_NDIMS = {s.name: len(s.shape) for s in layout.data_arrays(1, 1, 1, 1)}


def _ndim(root: Path, name: str) -> int:
    if name not in _NDIMS:
        raise StoreError(root, f"a done-record lists a file of {name}, not a data array")
    return _NDIMS[name]


def read_rows(arr: Any, root: Path, name: str, sel: Any) -> np.ndarray:
    """``arr[sel]`` (a zarr array of the store at ``root``), with a chunk that fails to decode
    (checksum mismatch, truncated shard) raised as :class:`StoreError` naming the shard file
    of the selection's first row."""
    try:
        return arr[sel]
    except StoreError:
        raise
    except Exception as e:  # zarr raises ValueError, RuntimeError, ... for a corrupt chunk
        first = sel.start if isinstance(sel, slice) else sel
        first = 0 if first is None else int(np.asarray(first).reshape(-1)[0])
        shard = (arr.shards or arr.chunks)[0]
        p = shard_file(root, name, first // shard, arr.ndim)
        why = "its checksum (crc32c) does not match" if "checksum" in str(e) else (
            f"{type(e).__name__}: {e}"
        )
        raise StoreError(
            root, f"{p}: cannot be read ({why}): the file is corrupt or truncated"
        ) from None


# shards a done object always has (never all fill: a 1 in every pose's corner, unit
# quaternions); checked for records of formats before 1.3, which list no files
NEVER_FILL = ("grasps/pose", "views/camera_pose", "views/grasps")


def verify_done(root: Path, done: Iterable[int], *, newest: int = 0) -> dict[int, str]:
    """Done objects (of ``done``) whose record's promise is broken, by index -> the problem.
    Every record's files are checked by size (:func:`check_files`); the ``newest`` records by
    ``finished`` time also by crc32c (a power cut loses the last writes first). A record that
    cannot be read counts as broken, as does one of a pre-1.3 format whose never-fill shards
    are missing."""
    from acbins.store import records

    recs: dict[int, DoneRecord | None] = {
        i: records.get(root, layout.record_key(layout.DONE, i), DoneRecord) for i in done
    }
    ok = [(r.finished, i) for i, r in recs.items() if r is not None]
    deep = {i for _, i in sorted(ok, reverse=True)[: max(newest, 0)]}
    out = {}
    for i, rec in recs.items():
        if rec is None:
            out[i] = "its done-record is unreadable"
            continue
        problem = check_files(root, rec, deep=i in deep)
        if problem is None and not rec.files:
            for name in NEVER_FILL:
                p = shard_file(root, name, i, _ndim(root, name))
                if not p.is_file():
                    problem = f"{name}: shard file {p} is missing"
                    break
        if problem is not None:
            out[i] = problem
    return out


def data_shard_paths(root: Path, index: int, names: Sequence[str]) -> dict[str, Path]:
    """Object ``index``'s shard file of each data array in ``names``."""
    return {n: shard_file(root, n, index, _ndim(root, n)) for n in names}


def data_digest(arrays: Iterable[np.ndarray]) -> str:
    """The done-record's ``sha256``: over each array's shape and bytes, in the given order (the
    writer's: :data:`acbins.store.writer.ARRAY_FIELDS`)."""
    h = hashlib.sha256()
    for a in arrays:
        h.update(str(a.shape).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


__all__ = [
    "check_files",
    "data_digest",
    "data_shard_paths",
    "digest_files",
    "file_crc32c",
    "fsync_paths",
    "missing_arrays",
    "read_rows",
    "shard_file",
    "verify_done",
]
