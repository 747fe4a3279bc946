"""Writing a store: create it, write one object's whole shard of every array, record it done.

All functions take the store *path* (tasks get paths, never open handles) and are safe to call
from many processes at once for *different* objects: each object is exactly one shard of every
per-object array (:mod:`acbins.store.layout`), and each record is its own key
(:mod:`acbins.store.records`). Two writers of the *same* object are the caller's bug (the
pipeline runs one task per object), as is a second run on the same store: the driver holds
:func:`acbins.store.lock.store_lock` for that.
"""

from __future__ import annotations

import os
import shutil
import socket
import traceback as tb
import uuid
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import zarr
from zarr.storage import LocalStore

import acbins
from acbins.bins import BinSpec
from acbins.outputs import foreign_entries, is_empty_dir, remove_owned, resolved
from acbins.seeds import object_seed
from acbins.store import integrity, layout, records
from acbins.store.errors import StoreError, StoreMismatch
from acbins.store.reader import Store, is_acbins_store, load_attrs
from acbins.store.schema import (
    Counts,
    DoneRecord,
    FailureRecord,
    IntrinsicsModel,
    RenderSettings,
    RootAttrs,
    SourceInfo,
)


class ObjectEntry(NamedTuple):
    """One object of the plan, as ``create_store`` takes it."""

    id: str
    category: str
    mesh_sha256: str
    split: str
    scale: float


# Compared in this order, so the error names the setting a user changed (settings.views) rather
# than what follows from it (counts.views). created and code_version may differ on resume.
_COMPARED = ("format_version", "settings", "source", "conventions", "counts", "intrinsics")


def _now() -> datetime:
    return datetime.now(UTC)


def _zstore(path: Path, read_only: bool = False) -> LocalStore:
    return LocalStore(path, read_only=read_only)


def create_array(group: zarr.Group, spec: layout.ArraySpec) -> zarr.Array:
    """The array ``spec`` describes, in ``group``, with its codecs (crc32c included)."""
    return group.create_array(
        spec.name,
        shape=spec.shape,
        dtype=spec.dtype,
        chunks=spec.chunks,
        shards=spec.shards,
        compressors=spec.compressors,
        fill_value=spec.fill_value,
        dimension_names=spec.dimension_names,
    )


def _objects_table(path: Path, objects: Iterable[Sequence[Any]]) -> list[ObjectEntry]:
    out = []
    for k, o in enumerate(objects):
        try:
            e = ObjectEntry(*o)
            e = ObjectEntry(
                str(e.id), str(e.category), str(e.mesh_sha256), str(e.split), float(e.scale)
            )
        except (TypeError, ValueError) as err:
            raise StoreError(
                path,
                f"object {k}: expected (id, category, mesh_sha256, split, "
                f"scale), got {o!r} ({err})",
            ) from None
        if e.split not in layout.SPLITS:
            raise StoreError(
                path, f"object {k} ({e.id}): split must be one of {layout.SPLITS}, got {e.split!r}"
            )
        if not e.id:
            raise StoreError(path, f"object {k}: empty id")
        if not np.isfinite(e.scale) or e.scale <= 0:
            raise StoreError(path, f"object {k} ({e.id}): scale must be positive, got {e.scale}")
        out.append(e)
    ids = [e.id for e in out]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise StoreError(path, f"object id {dup!r} appears more than once")
    return out


def first_difference(stored: Any, asked: Any, name: str) -> tuple[str, Any, Any] | None:
    if isinstance(stored, dict) and isinstance(asked, dict):
        for k in sorted(set(stored) | set(asked)):
            d = first_difference(stored.get(k), asked.get(k), f"{name}.{k}" if name else k)
            if d is not None:
                return d
        return None
    if isinstance(stored, list | tuple) and isinstance(asked, list | tuple):
        if len(stored) != len(asked):
            return name, stored, asked
        for i, (a, b) in enumerate(zip(stored, asked, strict=True)):
            d = first_difference(a, b, f"{name}[{i}]")
            if d is not None:
                return d
        return None
    return None if stored == asked else (name, stored, asked)


def _compare(path: Path, stored: RootAttrs, asked: RootAttrs, objects: list[ObjectEntry]) -> None:
    a, b = stored.model_dump(mode="json"), asked.model_dump(mode="json")
    for key in _COMPARED:
        d = first_difference(a[key], b[key], key)
        if d is not None:
            raise StoreMismatch(path, *d)
    table = Store(path).objects
    for field in ObjectEntry._fields:
        have = table.column(field).tolist()
        want = [getattr(e, field) for e in objects]
        d = first_difference(have, want, f"objects.{field}")
        if d is not None:
            raise StoreMismatch(path, *d)


def check_output_store(path: str | Path, *, overwrite: bool = False) -> bool:
    """Refuse (:class:`StoreError`) a store output at ``path`` that would touch a user's files:
    something that is not a folder, a non-empty folder that is not an acbins store
    (:func:`is_acbins_store`; with or without ``overwrite``), and with ``overwrite`` an acbins
    store whose folder also holds entries that are not the store's own
    (:data:`layout.STORE_ENTRIES`: overwrite removes only those). Returns whether ``path`` is an
    existing acbins store (to resume, or to replace with ``overwrite``). Deletes nothing; a
    command calls it before any work, :func:`create_store` again before it removes anything."""
    path = Path(path)
    if not path.exists():  # also a symlink to a store not made yet: it is made where it points
        return False
    if not path.is_dir():
        raise StoreError(path, "exists and is not a folder; refusing to touch it")
    if is_empty_dir(path):
        return False
    if not is_acbins_store(path):
        raise StoreError(
            path,
            "holds files but is not an acbins store (not a zarr store whose root attributes "
            "carry an acbins format_version); refusing to touch it, with or without overwrite",
        )
    if overwrite:
        foreign = foreign_entries(path, layout.STORE_ENTRIES)
        if foreign:
            more = " ..." if len(foreign) > 5 else ""
            raise StoreError(
                path,
                "overwrite removes only the store's own entries, but the folder also holds "
                f"{', '.join(foreign[:5])}{more}: move them out first",
            )
    return True


def create_store(
    path: str | Path,
    *,
    settings: RenderSettings | dict,
    objects: Iterable[Sequence[Any]],
    source: SourceInfo | dict | None = None,
    overwrite: bool = False,
) -> Store:
    """Create the store at ``path`` with every array at full shape, or open it for resume.

    ``objects`` are ``(id, category, mesh_sha256, split, scale)`` in store order (index = row).
    An existing store made with the same settings, source and objects is opened as is (resume);
    one made otherwise raises :class:`StoreMismatch` naming the first differing setting, unless
    ``overwrite``; with ``overwrite`` only an acbins store (:func:`is_acbins_store`) is replaced,
    and only its own entries (:data:`layout.STORE_ENTRIES`) are removed: a folder that also
    holds other files is refused. A non-empty folder that is not an acbins store is never
    touched.
    Returns the read-only :class:`Store`.
    """
    path = Path(path).absolute()
    settings = RenderSettings.model_validate(settings)
    source = None if source is None else SourceInfo.model_validate(source)
    table = _objects_table(path, objects)
    attrs = RootAttrs(
        intrinsics=IntrinsicsModel.from_settings(settings),
        settings=settings,
        source=source,
        code_version=acbins.__version__,
        counts=Counts(
            objects=len(table),
            views=settings.views,
            grasps=settings.grasps,
            points=settings.points,
        ),
        created=_now(),
    )
    if check_output_store(path, overwrite=overwrite):
        if not overwrite:
            _compare(path, load_attrs(path), attrs, table)
            return Store(path)
        remove_owned(path, layout.STORE_ENTRIES)
    # Built beside its final place (the resolved one: the path may be a symlink) and renamed
    # into it, so a crash never leaves a half-made store that a later run would take for one
    # to resume.
    real = resolved(path)
    tmp = real.with_name(f".{real.name}.{uuid.uuid4().hex}.creating")
    try:
        _build(tmp, attrs, table)
        os.rename(tmp, real)  # onto nothing, or an empty directory
    except OSError as e:
        raise StoreError(path, f"could not create the store: {e}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return Store(path)


def _build(path: Path, attrs: RootAttrs, table: list[ObjectEntry]) -> None:
    c = attrs.counts
    root = zarr.create_group(_zstore(path), attributes=attrs.model_dump(mode="json"))
    for spec in layout.object_arrays(c.objects):
        arr = create_array(root, spec)
        if not c.objects:
            continue
        if spec.name == layout.OBJECT_SEED:
            arr[:] = np.array([object_seed(attrs.settings.seed, e.id) for e in table], "i8")
            continue
        col = [getattr(e, spec.name.split("/")[1]) for e in table]
        arr[:] = np.array(col, dtype=np.dtypes.StringDType() if spec.dtype is str else "f8")
    for spec in layout.data_arrays(c.objects, c.views, c.grasps, c.points):
        create_array(root, spec)
    root.create_group("labels")
    for kind in (layout.DONE, layout.FAILURES):
        records.ensure_group(path, f"{kind}/labels")


def _open_array(path: Path, name: str) -> zarr.Array:
    try:
        return zarr.open_array(_zstore(path), path=name, mode="r+")
    except FileNotFoundError:
        raise StoreError(
            path,
            f"array {name} is missing: not an acbins store, or not created "
            "(create_store / create_labels first)",
        ) from None


def _check_index(path: Path, attrs: RootAttrs, index: int) -> int:
    if not 0 <= int(index) < attrs.counts.objects:
        raise StoreError(path, f"object index {index} out of range [0, {attrs.counts.objects})")
    return int(index)


def _as(path: Path, name: str, value: Any, shape: tuple[int, ...], dtype: str) -> np.ndarray:
    a = np.asarray(value)
    if a.shape != shape:
        raise StoreError(path, f"{name}: expected shape {shape}, got {a.shape}")
    if dtype == "bool":
        if a.dtype != np.bool_:
            raise StoreError(path, f"{name}: expected a boolean array, got {a.dtype}")
        return a
    if dtype == "i4":
        if a.dtype.kind not in "iu":
            raise StoreError(path, f"{name}: expected integers, got {a.dtype}")
        return a.astype(np.int32)
    if a.dtype.kind != "f":
        raise StoreError(path, f"{name}: expected floats, got {a.dtype}")
    out = a.astype(np.float32)
    if not np.isfinite(out).all():
        raise StoreError(path, f"{name}: holds NaN or inf")
    return out


def _object_id(path: Path, index: int) -> str:
    return str(zarr.open_array(_zstore(path, True), path="objects/id", mode="r")[index])


@dataclass(frozen=True)
class ObjectData:
    """One object's data, as the render stage makes it and :func:`write_object` stores it.

    ``pose`` (G,4,4) object-frame grasps, ``success`` (G,) bool, ``camera_pose`` (V,4,4) camera
    in the object frame (OpenCV), ``points`` (V,N,3) camera-frame points padded past
    ``n_points`` (V,), ``grasps7`` (V,G,7) camera-frame grasps (t, then quaternion wxyz). Metres.
    ``source_index`` (G,) ints >= 0: each grasp's row in the source file (None: left at the
    fill, -1)."""

    pose: np.ndarray
    success: np.ndarray
    camera_pose: np.ndarray
    points: np.ndarray
    n_points: np.ndarray
    grasps7: np.ndarray
    source_index: np.ndarray | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        """The store's array name of each field given, in the done-record's hash order."""
        out = {name: getattr(self, f) for name, f in ARRAY_FIELDS.items()}
        return {n: a for n, a in out.items() if a is not None}


# array name -> ObjectData field; the first six are validate.CORE, hashed in this order
ARRAY_FIELDS = {
    "grasps/pose": "pose",
    "grasps/success": "success",
    "views/camera_pose": "camera_pose",
    "views/points": "points",
    "views/n_points": "n_points",
    "views/grasps": "grasps7",
    "grasps/source_index": "source_index",
}


def write_object(path: str | Path, index: int, data: ObjectData) -> DoneRecord:
    """Write object ``index``'s whole shard of every data array in ``data``, then its
    done-record. Floats are stored as float32. A previous failure record of this object is
    removed."""
    path = Path(path).absolute()
    attrs = load_attrs(path)
    i = _check_index(path, attrs, index)
    c = attrs.counts
    shapes = layout.expected_shapes(c.views, c.grasps, c.points)
    given = data.arrays()
    source_index = data.source_index
    specs = {s.name: s for s in layout.data_arrays(c.objects, c.views, c.grasps, c.points)}
    specs = {n: s for n, s in specs.items() if n in given}
    arrays = {n: _as(path, n, v, shapes[n], specs[n].dtype) for n, v in given.items()}
    n = arrays["views/n_points"]
    if n.min(initial=0) < 0 or n.max(initial=0) > c.points:
        raise StoreError(path, f"views/n_points: values must be in [0, {c.points}]")
    if source_index is not None and arrays["grasps/source_index"].min(initial=0) < 0:
        raise StoreError(path, "grasps/source_index: values must be >= 0")
    # Any old shard of this object goes first: zarr reads an existing shard before replacing
    # it, so a corrupt one (the reason an object is redone) would fail the write.
    shard_paths = integrity.data_shard_paths(path, i, list(specs))
    for p in shard_paths.values():
        p.unlink(missing_ok=True)
    # The record is written only after every array: resume trusts the record, nothing else.
    for name, spec in specs.items():
        _open_array(path, name)[spec.rows(i, c.views)] = (
            arrays[name][None] if spec.per == "object" else arrays[name]
        )
    # The shards reach the disk before the record does (a power cut must not leave a record
    # whose data is lost), and the record lists each file's size and crc32c for resume to
    # check (acbins.store.integrity; the cost is in BENCHMARKS.md).
    integrity.fsync_paths(shard_paths.values())
    rec = DoneRecord(
        index=i,
        id=_object_id(path, i),
        stage="write",
        sha256=integrity.data_digest(arrays.values()),
        files=integrity.digest_files(shard_paths),
        finished=_now(),
        host=socket.gethostname(),
        pid=os.getpid(),
        code_version=acbins.__version__,
    )
    records.put(path, layout.record_key(layout.DONE, i), rec)
    records.remove(path, layout.record_key(layout.FAILURES, i))
    return rec


def write_failure(
    path: str | Path,
    index: int,
    stage: str,
    error: BaseException | str,
    *,
    bins: BinSpec | None = None,
) -> FailureRecord:
    """Record that object ``index`` failed in ``stage`` (replacing an earlier failure record).

    ``error`` may be the exception (its type, message and traceback are kept) or a message.
    With ``bins`` it is a failure of that resolution's labels.
    """
    path = Path(path).absolute()
    spec_name = None if bins is None else bins.name
    attrs = load_attrs(path)
    i = _check_index(path, attrs, index)
    if isinstance(error, BaseException):
        etype, msg = type(error).__name__, str(error)
        trace = "".join(tb.format_exception(error)) if error.__traceback__ else None
    else:
        etype, msg, trace = "", str(error), None  # a message: no exception type to record
    rec = FailureRecord(
        index=i,
        id=_object_id(path, i),
        stage=stage,
        spec=spec_name,
        error_type=etype,
        message=msg,
        traceback=trace,
        time=_now(),
        host=socket.gethostname(),
        pid=os.getpid(),
        code_version=acbins.__version__,
    )
    if spec_name is not None:
        records.require_label_spec(path, spec_name)
    records.put(path, layout.record_key(layout.FAILURES, i, spec_name), rec)
    return rec


