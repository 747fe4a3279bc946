"""Reading a store: :func:`open` gives a typed, read-only, lazy :class:`Store`.

Opening reads and validates only the root attributes (a store of a newer major format version
is refused). Arrays are opened on first use, per process: a :class:`Store` made before a fork
(or pickled into DataLoader / Dask workers) re-opens its arrays in the new process and carries
no file handles across (zarr's LocalStore keeps none open between reads anyway).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import zarr
from pydantic import ValidationError
from zarr.storage import LocalStore

from acbins.errors import SourceError
from acbins.seeds import object_seed
from acbins.store import layout, meshes, records
from acbins.store.errors import StoreError, StoreVersionError
from acbins.store.integrity import read_rows
from acbins.store.schema import (
    FORMAT_MAJOR,
    FORMAT_VERSION,
    FailureRecord,
    LabelSpec,
    RootAttrs,
    parse_version,
    strip_unknown,
)
from acbins.store.shards import ShardFile

if TYPE_CHECKING:
    import trimesh


def load_attrs(path: str | Path) -> RootAttrs:
    """The validated root attributes of the store at ``path``.

    Raises :class:`StoreVersionError` for a newer major format version, :class:`StoreError` for
    anything that is not an acbins store.
    """
    path = Path(path).absolute()
    from acbins.store.swap import finish_interrupted

    finish_interrupted(path)  # an in-place split killed mid-swap: completed before reading
    try:
        doc = json.loads((path / "zarr.json").read_bytes())
    except FileNotFoundError:
        raise StoreError(path, "no zarr store here (zarr.json missing)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise StoreError(path, f"zarr.json is not valid JSON: {e}") from None
    if not isinstance(doc, dict) or doc.get("zarr_format") != 3 or doc.get("node_type") != "group":
        raise StoreError(path, "not a zarr v3 group")
    attrs = doc.get("attributes") or {}
    version = attrs.get("format_version")
    if not isinstance(version, str):
        raise StoreError(path, "not an acbins store (no format_version in the root attributes)")
    try:
        major, minor, _ = parse_version(version)
    except ValueError as e:
        raise StoreError(path, str(e)) from None
    ours = parse_version(FORMAT_VERSION)
    if major > FORMAT_MAJOR:
        raise StoreVersionError(
            path,
            f"store format {version} is newer than this acbins reads ({FORMAT_MAJOR}.x, "
            f"acbins {_code_version()}); upgrade acbins to read it",
        )
    if major < FORMAT_MAJOR:  # pragma: no cover - there is no older major version yet
        raise StoreVersionError(path, f"store format {version} is older than {FORMAT_MAJOR}.x")
    if minor > ours[1]:
        attrs = strip_unknown(RootAttrs, attrs)
    try:
        return RootAttrs.model_validate(attrs)
    except ValidationError as e:
        raise StoreError(path, f"invalid root attributes: {e}") from None


def is_acbins_store(path: str | Path) -> bool:
    """Whether ``path`` is recognisably an acbins store: its root ``zarr.json`` is a zarr v3
    group whose attributes carry acbins' ``format_version`` and ``conventions`` (any version,
    also one this code cannot read). A bare zarr group, or a stray ``zarr.json``, is not."""
    try:
        doc = json.loads((Path(path) / "zarr.json").read_bytes())
    except (OSError, ValueError):
        return False
    attrs = doc.get("attributes") if isinstance(doc, dict) else None
    return (
        isinstance(attrs, dict)
        and doc.get("node_type") == "group"
        and isinstance(attrs.get("format_version"), str)
        and isinstance(attrs.get("conventions"), dict)
    )


def _code_version() -> str:
    import acbins

    return acbins.__version__


@dataclass(frozen=True)
class ObjectTable:
    """``objects/*``: one entry per object, in store order."""

    id: np.ndarray
    category: np.ndarray
    mesh_sha256: np.ndarray
    split: np.ndarray
    scale: np.ndarray
    seed: np.ndarray  # (O,) i8, acbins.seeds.object_seed(root seed, id)

    def __len__(self) -> int:
        return len(self.id)

    def column(self, name: str) -> np.ndarray:
        return getattr(self, name)

    def index(self, object_id: str) -> int:
        """Store index of the object with this id."""
        hits = np.flatnonzero(self.id == object_id)
        if hits.size == 0:
            raise KeyError(object_id)
        return int(hits[0])


class ViewBlock(NamedTuple):
    """One object's views (leading axis V), or one view (no leading axis). Camera frame
    (OpenCV), metres; ``grasps7`` is translation then quaternion w, x, y, z."""

    camera_pose: np.ndarray
    points: np.ndarray
    n_points: np.ndarray
    grasps7: np.ndarray


class GraspBlock(NamedTuple):
    """One object's grasps in the object frame: ``pose`` (G, 4, 4), ``success`` (G,)."""

    pose: np.ndarray
    success: np.ndarray


class Store:
    """Read-only access to an acbins store. Safe to pickle and to use after fork."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path).absolute()
        self.attrs: RootAttrs = load_attrs(self.path)
        self._arrays: dict[str, zarr.Array] = {}
        self._shards: dict[str, ShardFile | None] = {}
        self._pid = os.getpid()
        self._objects: ObjectTable | None = None
        self._source_files: dict[str, Path] | None = None

    # -- pickling / fork: carry the path and the attributes, never open arrays ------------------
    def __getstate__(self) -> dict:
        return {"path": self.path, "attrs": self.attrs, "objects": self._objects}

    def __setstate__(self, state: dict) -> None:
        self.path = state["path"]
        self.attrs = state["attrs"]
        self._objects = state["objects"]
        self._arrays = {}
        self._shards = {}
        self._pid = os.getpid()
        self._source_files = None

    def __repr__(self) -> str:
        c = self.attrs.counts
        return (
            f"Store({str(self.path)!r}, objects={c.objects}, views={c.views}, "
            f"grasps={c.grasps}, points={c.points})"
        )

    def _array(self, name: str) -> zarr.Array:
        self._reopen_after_fork()
        arr = self._arrays.get(name)
        if arr is None:
            try:
                arr = zarr.open_array(LocalStore(self.path, read_only=True), path=name, mode="r")
            except FileNotFoundError:
                raise StoreError(self.path, f"array {name} is missing") from None
            self._arrays[name] = arr
        return arr

    def _reopen_after_fork(self) -> None:
        # a forked child opens its own arrays (the parent's hold no state it may share)
        if self._pid != os.getpid():
            self._arrays, self._shards, self._pid = {}, {}, os.getpid()

    def _object_block(self, name: str, i: int) -> np.ndarray:
        """Object ``i``'s rows of array ``name`` (V rows for ``views/*`` and ``labels/*``, its
        one row, without the leading axis, for ``grasps/*``): the shard file read directly
        when its layout allows (:mod:`acbins.store.shards`; ~3x faster), else through zarr."""
        per_view = not name.startswith("grasps/")
        self._reopen_after_fork()
        if name not in self._shards:
            self._shards[name] = ShardFile.open(self.path, name)
        sf = self._shards[name]
        if sf is not None and sf.shard_shape[0] == (self.n_views if per_view else 1):
            block = sf.read((i,) + (0,) * (len(sf.shape) - 1))
            return block if per_view else block[0]
        arr = self._array(name)
        return read_rows(arr, self.path, name, self._rows(i) if per_view else i)

    # -- sizes ---------------------------------------------------------------------------------
    @property
    def n_objects(self) -> int:
        return self.attrs.counts.objects

    @property
    def n_views(self) -> int:
        return self.attrs.counts.views

    @property
    def n_grasps(self) -> int:
        return self.attrs.counts.grasps

    @property
    def n_points(self) -> int:
        return self.attrs.counts.points

    def __len__(self) -> int:
        return self.n_objects

    # -- objects and records -------------------------------------------------------------------
    @property
    def objects(self) -> ObjectTable:
        """The object table (read once, then cached)."""
        if self._objects is None:
            from acbins.store.table import read_column  # shard files directly: ~100x zarr

            cols = {
                n.split("/")[1]: read_column(self.path, n)
                for n in (*layout.OBJECT_ARRAYS, "objects/scale")
            }
            if parse_version(self.attrs.format_version)[:2] >= layout.SEED_SINCE:
                seed = read_column(self.path, layout.OBJECT_SEED).astype(np.int64)
            else:  # made before objects/seed was stored: the same derivation
                root = self.attrs.settings.seed
                seed = np.array([object_seed(root, str(i)) for i in cols["id"]], np.int64)
            self._objects = ObjectTable(seed=seed, **cols)
        return self._objects

    # -- where an object comes from (acbins.store.meshes) -----------------------------------
    def source_files(self) -> dict[str, Path]:
        """Object id -> grasp file of the store's source folder (listed once, then kept).
        Raises :class:`~acbins.errors.SourceError` when there is no single source folder or
        it cannot be listed."""
        if self._source_files is None:
            if self.attrs.source is None:
                raise SourceError(self.path, "the store records no single source folder")
            self._source_files = meshes.source_files(self.attrs.source.path)
        return self._source_files

    def source_file(self, index: int) -> Path | None:
        """Object ``index``'s grasp file in the source folder; None when not there."""
        try:
            files = self.source_files()
        except (OSError, ValueError):  # SourceError is a ValueError
            return None
        return files.get(str(self.objects.id[index]))

    def mesh(self, index: int) -> trimesh.Trimesh | None:
        """Object ``index``'s mesh in the object frame (scale applied), checked against its
        recorded hash; None when unreachable or changed."""
        path = self.source_file(index)
        if path is None:
            return None
        return meshes.checked_mesh(path, str(self.objects.mesh_sha256[index]))

    def object_info(self, index: int) -> dict | None:
        """Object ``index``'s physical properties from its grasp file (Acronym's ``object/``
        group: mass, com, inertia, density, friction); None without a readable file."""
        path = self.source_file(index)
        return None if path is None else meshes.object_info(path)

    @property
    def done(self) -> np.ndarray:
        """(O,) bool: which objects have a done-record (re-read on every access)."""
        return self._mask(records.indices(self.path, layout.DONE))

    def labels_done(self, spec_name: str) -> np.ndarray:
        """(O,) bool: which objects have ``spec_name`` labels recorded done."""
        return self._mask(records.indices(self.path, layout.DONE, spec_name))

    def _mask(self, idx: list[int]) -> np.ndarray:
        m = np.zeros(self.n_objects, dtype=bool)
        idx_arr = np.asarray([i for i in idx if i < self.n_objects], dtype=np.int64)
        m[idx_arr] = True
        return m

    @property
    def failures(self) -> dict[int, FailureRecord]:
        """Failure records of the data stages, by object index."""
        return records.all_records(self.path, layout.FAILURES, FailureRecord)

    def label_failures(self, spec_name: str) -> dict[int, FailureRecord]:
        return records.all_records(self.path, layout.FAILURES, FailureRecord, spec_name)

    # -- per-object data -----------------------------------------------------------------------
    def _check(self, index: int, require_done: bool, spec: str | None = None) -> int:
        i = int(index)
        if not 0 <= i < self.n_objects:
            raise StoreError(self.path, f"object index {index} out of range [0, {self.n_objects})")
        if (
            require_done
            and not (self.path / layout.record_key(layout.DONE, i, spec) / "zarr.json").is_file()
        ):
            what = "data" if spec is None else f"labels {spec}"
            raise StoreError(
                self.path,
                f"object {i} has no done-record for its {what} (not written yet, or failed)",
            )
        return i

    def _rows(self, i: int) -> slice:
        return slice(i * self.n_views, (i + 1) * self.n_views)

    def views(self, index: int, *, require_done: bool = True) -> ViewBlock:
        """Object ``index``'s V views: camera_pose (V,4,4), points (V,N,3), n_points (V,),
        grasps7 (V,G,7)."""
        i = self._check(index, require_done)
        return ViewBlock(
            *(
                self._object_block(f"views/{n}", i)
                for n in ("camera_pose", "points", "n_points", "grasps")
            )
        )

    def view(self, index: int, view: int, *, require_done: bool = True) -> ViewBlock:
        """One view of object ``index``; reads only that view's chunks."""
        i = self._check(index, require_done)
        if not 0 <= int(view) < self.n_views:
            raise StoreError(self.path, f"view {view} out of range [0, {self.n_views})")
        r = i * self.n_views + int(view)
        names = [f"views/{n}" for n in ("camera_pose", "points", "n_points", "grasps")]
        return ViewBlock(*(read_rows(self._array(n), self.path, n, r) for n in names))

    def grasps(self, index: int, *, require_done: bool = True) -> GraspBlock:
        """Object ``index``'s object-frame grasps: pose (G,4,4), success (G,) bool."""
        i = self._check(index, require_done)
        return GraspBlock(
            self._object_block("grasps/pose", i), self._object_block("grasps/success", i)
        )

    def label_specs(self) -> list[str]:
        """Names of the label arrays (e.g. ``["y8p4", "y16p8"]``), sorted."""
        d = self.path / "labels"
        try:
            names = [e.name for e in os.scandir(d) if (Path(e.path) / "zarr.json").is_file()]
        except FileNotFoundError:
            return []
        return sorted(names)

    def label_spec(self, spec_name: str) -> LabelSpec:
        """The attributes of ``labels/{spec_name}``."""
        return LabelSpec.model_validate(dict(self._array(f"labels/{spec_name}").attrs))

    def labels(self, spec_name: str, index: int, *, require_done: bool = True) -> np.ndarray:
        """Object ``index``'s labels (V, G, 2) u1 ``[c_pitch, c_yaw]`` of ``spec_name``."""
        if spec_name not in self.label_specs():
            raise StoreError(
                self.path, f"no labels {spec_name!r}; the store has {self.label_specs() or 'none'}"
            )
        i = self._check(index, require_done, spec_name)
        return self._object_block(f"labels/{spec_name}", i)


def open_store(path: str | Path) -> Store:
    """Open the store at ``path`` read-only (reads only its root attributes now)."""
    return Store(path)
