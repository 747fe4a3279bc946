"""Checking a store against its schema and against itself (``acbins validate``).

:func:`validate` returns every :class:`Defect` it finds; each names the array, record or
object and says what is wrong. A store of a newer major format version is refused
(:class:`~acbins.store.errors.StoreVersionError`), never half-checked. :func:`check_schemas`
compares a ``schemas/`` folder with the JSON Schema files the code's models generate.

What "missing" means: zarr writes no chunk that holds only the fill value, so a shard file's
absence is not a defect by itself. For a done object it is one exactly where the data cannot be
all fill: every grasp pose, camera pose and camera-frame grasp has a non-zero entry (a 1 in a
pose's corner, a unit quaternion), and labels are never the fill 255. ``grasps/success`` may be
all False and ``views/points`` / ``views/n_points`` all 0 (every view missed the object), so
their absence is legitimate, as long as they agree with each other.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zarr
from pydantic import BaseModel
from zarr.storage import LocalStore

from acbins import conventions, se3
from acbins.bins import MAX_BINS_PER_AXIS, BinSpec
from acbins.seeds import object_seed
from acbins.store import layout, records
from acbins.store.errors import StoreError, StoreVersionError
from acbins.store.integrity import check_files, data_digest, read_rows
from acbins.store.lineage import lineage_defects
from acbins.store.reader import Store, load_attrs
from acbins.store.schema import (
    CHECKSUM_SINCE,
    DoneRecord,
    FailureRecord,
    IntrinsicsModel,
    LabelSpec,
    RootAttrs,
    json_schemas,
    parse_version,
)

# float32 storage of float64 inputs: errors ~1e-7; these bounds are far above that and far
# below any real mistake (a wrong frame moves a grasp by centimetres and radians).
RIGID_TOL = 1e-3
QUAT_NORM_TOL = 1e-3
TRANSLATION_TOL = 1e-4  # m
ROTATION_TOL = 1e-3  # max abs difference of rotation matrix entries
# A label may differ from the one recomputed here where the approach lies this close (in bin
# widths) to a bin edge, or this close to a pole (sin pitch), where float32 rounding of the
# stored quaternion decides the side.
EDGE_TOL = 1e-4
POLE_TOL = 1e-3
MAX_LISTED = 5  # object indices quoted per defect

# The per-object arrays every store has, in the order the writer hashes them for its
# done-record; arrays added by later minor versions follow (hashed when written).
CORE = (
    "grasps/pose",
    "grasps/success",
    "views/camera_pose",
    "views/points",
    "views/n_points",
    "views/grasps",
)
SINCE = {"grasps/source_index": (1, 1), layout.OBJECT_SEED: layout.SEED_SINCE}  # array -> the
# format version that added it


@dataclass(frozen=True)
class Defect:
    """One thing wrong with a store: ``where`` names the array, record or object, ``what``
    says what is wrong. ``index`` is the object index where one object is concerned."""

    where: str
    what: str
    index: int | None = None

    def __str__(self) -> str:
        return f"{self.where}: {self.what}"


def _zopen(path: Path, name: str) -> zarr.Array | None:
    try:
        return zarr.open_array(LocalStore(path, read_only=True), path=name, mode="r")
    except (OSError, ValueError, KeyError, TypeError):  # absent, a group, or bad metadata
        return None


def _listed(idx: Iterable[int]) -> str:
    idx = list(idx)
    more = f" and {len(idx) - MAX_LISTED} more" if len(idx) > MAX_LISTED else ""
    return ", ".join(map(str, idx[:MAX_LISTED])) + more


# --- the root ----------------------------------------------------------------------------------
def _root_defects(attrs: RootAttrs) -> list[Defect]:
    out = []
    ours = conventions.record()
    have = attrs.conventions
    for key in sorted(set(ours) | set(have)):
        if key not in have:
            out.append(Defect("root conventions", f"{key!r} is missing (this code: {ours[key]!r})"))
        elif key not in ours:
            out.append(Defect("root conventions", f"unknown entry {key!r} = {have[key]!r}"))
        elif have[key] != ours[key]:
            out.append(
                Defect(
                    "root conventions",
                    f"{key!r} is {have[key]!r}, this code uses {ours[key]!r}",
                )
            )
    want = IntrinsicsModel.from_settings(attrs.settings).model_dump()
    got = attrs.intrinsics.model_dump()
    for key, w in want.items():
        if not math.isclose(float(got[key]), float(w), rel_tol=1e-9, abs_tol=1e-9):
            out.append(
                Defect(
                    "root intrinsics",
                    f"{key} is {got[key]}, but the settings (width, height, yfov_deg) give {w}",
                )
            )
    return out


# --- array structure ---------------------------------------------------------------------------
def _dtype_ok(arr: zarr.Array, want: object) -> bool:
    if want is str:
        return arr.dtype.kind == "T"  # zarr's variable-length UTF-8 (numpy StringDType)
    return np.dtype(arr.dtype) == np.dtype(want)


def _checksummed(path: Path, name: str) -> bool:
    """Whether every chunk of array ``name`` ends in a crc32c (format 1.3's codec chain)."""
    import json

    try:
        codecs = json.loads((path / name / "zarr.json").read_bytes())["codecs"]
        inner = codecs[0]["configuration"]["codecs"] if len(codecs) == 1 else codecs
        return inner[-1]["name"] == "crc32c"
    except (OSError, ValueError, KeyError, IndexError, TypeError):
        return False


def _structure(
    path: Path, spec: layout.ArraySpec, version: tuple[int, int] | None = None
) -> tuple[zarr.Array | None, list[Defect]]:
    arr = _zopen(path, spec.name)
    if arr is None:
        return None, [Defect(spec.name, "array is missing or unreadable")]
    out = []
    unchecked = []  # a defect, but the data can still be checked
    if version is not None and version >= CHECKSUM_SINCE and not _checksummed(path, spec.name):
        v = ".".join(map(str, CHECKSUM_SINCE))
        unchecked.append(
            Defect(spec.name, f"chunks carry no crc32c checksum (format {v} requires it)")
        )
    if tuple(arr.shape) != spec.shape:
        out.append(Defect(spec.name, f"shape is {tuple(arr.shape)}, expected {spec.shape}"))
    if not _dtype_ok(arr, spec.dtype):
        want = "str (variable-length UTF-8)" if spec.dtype is str else np.dtype(spec.dtype)
        out.append(Defect(spec.name, f"dtype is {arr.dtype}, expected {want}"))
    shards = None if arr.shards is None else tuple(arr.shards)
    if shards != spec.shards:
        out.append(
            Defect(spec.name, f"shards are {shards}, expected {spec.shards} (one object a shard)")
        )
    fill = arr.fill_value
    fill = fill.item() if isinstance(fill, np.generic) else fill
    if not out and fill != spec.fill_value:
        out.append(Defect(spec.name, f"fill value is {fill!r}, expected {spec.fill_value!r}"))
    dims = tuple(arr.metadata.dimension_names or ())
    if dims != spec.dimension_names:
        out.append(
            Defect(spec.name, f"dimension names are {dims}, expected {spec.dimension_names}")
        )
    return (None if out else arr), out + unchecked


# --- objects and records -----------------------------------------------------------------------
def _objects_defects(table: dict[str, np.ndarray], root_seed: int) -> list[Defect]:
    out = []
    ids = table.get("objects/id")
    if ids is not None:
        empty = np.flatnonzero(ids == "")
        if empty.size:
            out.append(Defect("objects/id", f"empty id at index {_listed(empty)}"))
        uniq, counts = np.unique(ids[ids != ""], return_counts=True)
        if (counts > 1).any():
            out.append(Defect("objects/id", f"ids appear more than once: {uniq[counts > 1][:5]}"))
    split = table.get("objects/split")
    if split is not None:
        bad = np.flatnonzero(~np.isin(split.astype(object), list(layout.SPLITS)))
        if bad.size:
            out.append(
                Defect("objects/split", f"not one of {layout.SPLITS} at index {_listed(bad)}")
            )
    scale = table.get("objects/scale")
    if scale is not None:
        bad = np.flatnonzero(~(np.isfinite(scale) & (scale > 0)))
        if bad.size:
            out.append(Defect("objects/scale", f"not a positive number at index {_listed(bad)}"))
    seed = table.get(layout.OBJECT_SEED)
    if seed is not None and ids is not None:
        want = np.array([object_seed(root_seed, str(i)) for i in ids], dtype=np.int64)
        bad = np.flatnonzero(np.asarray(seed) != want)
        if bad.size:
            out.append(
                Defect(
                    layout.OBJECT_SEED,
                    f"not the seed derived from the root seed and the id at index {_listed(bad)}",
                )
            )
    return out


def _record_defects(
    path: Path,
    kind: str,
    model: type[BaseModel],
    n_objects: int,
    ids: np.ndarray | None,
    spec: str | None = None,
) -> tuple[list[int], list[Defect]]:
    """Valid record indices of ``kind`` (``spec``), and the defects of the invalid ones."""
    stage = None if kind == layout.FAILURES else ("write" if spec is None else "label")
    good, out = [], []
    for i in records.indices(path, kind, spec):
        key = layout.record_key(kind, i, spec)
        if i >= n_objects:
            out.append(Defect(key, f"record for object {i}, but the store has {n_objects}", i))
            continue
        rec = records.get(path, key, model)
        if rec is None:
            out.append(Defect(key, f"record of object {i} is unreadable or invalid", i))
            continue
        problems = []
        if rec.index != i:
            problems.append(f"says index {rec.index}")
        if ids is not None and rec.id != ids[i]:
            problems.append(f"says id {rec.id!r}, objects/id is {ids[i]!r}")
        if stage is not None and rec.stage != stage:
            problems.append(f"stage is {rec.stage!r}, expected {stage!r}")
        if getattr(rec, "spec", None) != spec:
            problems.append(f"spec is {rec.spec!r}, expected {spec!r}")
        if problems:
            out.append(Defect(key, f"record of object {i} " + "; ".join(problems), i))
            continue
        good.append(i)
    return good, out


# --- per-object data ---------------------------------------------------------------------------
def _shard_exists(path: Path, arr: zarr.Array, spec: layout.ArraySpec, index: int) -> bool:
    coords = (index,) + (0,) * (len(spec.shape) - 1)  # the object's shard along axis 0
    return (path / spec.name / arr.metadata.encode_chunk_key(coords)).is_file()


def _approach7(grasps7: np.ndarray) -> np.ndarray:
    """Approach vectors (..., 3): third column of the rotation of 7-vectors (t, wxyz)."""
    return se3.matrix_from_quat(grasps7[..., 3:7])[..., :, conventions.APPROACH_AXIS]


def label_mismatches(labels: np.ndarray, grasps7: np.ndarray, spec: BinSpec) -> np.ndarray:
    """Boolean ``(...)``: stored labels ``(..., 2)`` that differ from what :mod:`acbins.bins`
    computes from camera-frame grasps ``(..., 7)`` (t, quaternion wxyz), away from bin edges
    and poles. Grasps that are not finite unit quaternions are not judged here."""
    q = grasps7[..., 3:7].astype(np.float64)
    ok = np.isfinite(grasps7).all(axis=-1) & (np.abs(np.linalg.norm(q, axis=-1) - 1) < 0.1)
    out = np.zeros(labels.shape[:-1], dtype=bool)
    if not ok.any():
        return out
    a = _approach7(grasps7[ok].astype(np.float64))
    pitch, yaw = spec.angles(a)
    want = spec.label_angles(pitch, yaw)
    lab = labels[ok]
    fp = spec.np * pitch / math.pi
    fy = spec.ny * yaw / (2 * math.pi)
    near_p = np.abs(fp - np.round(fp)) < EDGE_TOL
    near_y = (np.abs(fy - np.round(fy)) < EDGE_TOL) | (np.sin(pitch) < POLE_TOL)
    bad = ((lab[..., 0] != want[..., 0]) & ~near_p) | ((lab[..., 1] != want[..., 1]) & ~near_y)
    out[ok] = bad
    return out


def _count(where: str, what: str, n: int, total: int, index: int) -> list[Defect]:
    return [Defect(where, f"{what} ({n} of {total})", index)] if n else []


def _object_defects(
    path: Path,
    i: int,
    label: str,
    arrays: dict[str, zarr.Array],
    specs: dict[str, layout.ArraySpec],
    record: DoneRecord | None,
    n_views: int,
    n_points_max: int,
    sample: int | None,
    rng: np.random.Generator,
) -> tuple[list[Defect], np.ndarray | None]:
    """Defects of done object ``i``'s data (``label`` is how to name it), and its
    ``views/grasps`` block (V, G, 7), which the label checks reuse (None: unreadable)."""
    out: list[Defect] = []
    rows = {n: s.rows(i, n_views) for n, s in specs.items()}
    exists = {n: _shard_exists(path, arrays[n], specs[n], i) for n in specs}

    def where(name: str) -> str:
        return f"{name}, object {label}"

    problem = None if record is None else check_files(path, record, deep=True)
    if problem is not None:
        out.append(Defect(where("files"), f"{problem}: changed or lost after the write", i))
    for name in ("grasps/pose", "views/camera_pose", "views/grasps"):
        if not exists[name]:
            out.append(Defect(where(name), "done, but its shard is missing (no data written)", i))
    try:
        d = {n: read_rows(arrays[n], path, n, rows[n]) for n in specs}
    except StoreError as e:  # a chunk that fails its checksum, a truncated shard
        return [*out, Defect(f"data, object {label}", e.reason, i)], None
    d = {n: (v[0] if specs[n].per == "object" else v) for n, v in d.items()}
    n = d["views/n_points"]
    if exists["views/points"] and not exists["views/n_points"]:
        out.append(Defect(where("views/n_points"), "shard is missing but views/points has data", i))
    if exists["views/n_points"] and (n > 0).any() and not exists["views/points"]:
        out.append(
            Defect(where("views/points"), "shard is missing but n_points says views have points", i)
        )
    hashed = [d[k] for k in CORE]
    for name in SINCE:
        if name in d and exists[name]:  # written by the writer, so part of its hash
            hashed.append(d[name])
            bad = int((d[name] < 0).sum())
            out += _count(where(name), "negative (only the fill, -1, may be)", bad, d[name].size, i)
    if record is not None and data_digest(hashed) != record.sha256:
        out.append(
            Defect(
                where("data"),
                "differ from what the writer recorded in its done-record (sha256): changed "
                "or lost after the write",
                i,
            )
        )

    for name in ("grasps/pose", "views/camera_pose", "views/points", "views/grasps"):
        bad = int((~np.isfinite(d[name])).sum())
        out += _count(where(name), "holds NaN or inf", bad, d[name].size, i)
    bad_n = (n < 0) | (n > n_points_max)
    out += _count(
        where("views/n_points"), f"outside [0, {n_points_max}]", int(bad_n.sum()), n.size, i
    )

    pts = d["views/points"]
    valid = np.arange(pts.shape[1])[None, :] < np.clip(n, 0, n_points_max)[:, None]
    z = pts[..., 2]
    behind = valid & np.isfinite(z) & (z <= 0)
    out += _count(
        where("views/points"),
        "valid points at or behind the camera (z <= 0)",
        int(behind.sum()),
        int(valid.sum()),
        i,
    )

    pose, cam, g7 = d["grasps/pose"], d["views/camera_pose"], d["views/grasps"]
    bad_pose = se3.rigidity_error(pose) > RIGID_TOL
    out += _count(where("grasps/pose"), "not rigid transforms", int(bad_pose.sum()), len(pose), i)
    bad_cam = se3.rigidity_error(cam) > RIGID_TOL
    out += _count(
        where("views/camera_pose"), "not rigid transforms", int(bad_cam.sum()), len(cam), i
    )
    q = g7[..., 3:7].astype(np.float64)
    qn = np.linalg.norm(q, axis=-1)
    bad_q = ~(np.abs(qn - 1) <= QUAT_NORM_TOL)
    out += _count(
        where("views/grasps"), "quaternions not of unit length", int(bad_q.sum()), bad_q.size, i
    )
    neg_w = (q[..., 0] < -1e-6) & ~bad_q
    out += _count(
        where("views/grasps"),
        "quaternions with w < 0 (convention: w >= 0)",
        int(neg_w.sum()),
        neg_w.size,
        i,
    )

    # views/grasps == pose_to_7(inv(camera_pose) @ grasps/pose), on a sample of views
    views = (
        np.arange(n_views)
        if sample is None
        else np.sort(rng.choice(n_views, size=min(sample, n_views), replace=False))
    )
    views = views[~bad_cam[views]]
    if views.size and not bad_pose.all():
        gi = np.flatnonzero(~bad_pose)
        want = se3.inverse(cam[views].astype(np.float64))[:, None] @ pose[gi].astype(np.float64)
        got = g7[views][:, gi].astype(np.float64)
        okq = ~bad_q[views][:, gi] & np.isfinite(got).all(axis=-1)
        t_err = np.abs(got[..., :3] - want[..., :3, 3]).max(axis=-1)
        R = se3.matrix_from_quat(np.where(okq[..., None], got[..., 3:7], [1.0, 0, 0, 0]))
        r_err = np.abs(R - want[..., :3, :3]).max(axis=(-1, -2))
        wrong = okq & ((t_err > TRANSLATION_TOL) | (r_err > ROTATION_TOL))
        if wrong.any():
            out.append(
                Defect(
                    where("views/grasps"),
                    "inconsistent with grasps/pose and views/camera_pose "
                    f"(inv(camera_pose) @ pose): {int(wrong.sum())} of {wrong.size} sampled "
                    f"grasps in views {_listed(views)}; max error "
                    f"{t_err[okq].max():.3g} m, {r_err[okq].max():.3g} in rotation",
                    i,
                )
            )
    return out, g7


def _labels_defects(
    path: Path,
    i: int,
    label: str,
    spec: BinSpec,
    arr: zarr.Array,
    aspec: layout.ArraySpec,
    record: DoneRecord | None,
    g7: np.ndarray | None,
    n_views: int,
) -> list[Defect]:
    where = f"{aspec.name}, object {label}"
    if not _shard_exists(path, arr, aspec, i):
        return [Defect(where, "labels done, but their shard is missing (no labels written)", i)]
    try:
        lab = read_rows(arr, path, aspec.name, aspec.rows(i, n_views))
    except StoreError as e:
        return [Defect(where, e.reason, i)]
    out: list[Defect] = []
    if record is not None and data_digest([lab]) != record.sha256:
        out.append(Defect(where, "differ from what the labeller recorded (sha256)", i))
    unwritten = (lab == layout.LABEL_FILL).any(axis=-1)
    out += _count(
        where, "unwritten labels (fill value 255)", int(unwritten.sum()), unwritten.size, i
    )
    bad = ~unwritten & ((lab[..., 0] >= spec.np) | (lab[..., 1] >= spec.ny))
    out += _count(
        where,
        f"labels out of range (c_pitch < {spec.np}, c_yaw < {spec.ny})",
        int(bad.sum()),
        bad.size,
        i,
    )
    if g7 is not None:
        wrong = label_mismatches(lab, g7, spec) & ~unwritten & ~bad
        out += _count(
            where, "labels differ from the bins of views/grasps", int(wrong.sum()), wrong.size, i
        )
    return out


def _label_spec_defects(name: str, arr: zarr.Array) -> tuple[BinSpec | None, list[Defect]]:
    """The resolution stored under ``labels/{name}`` and what is wrong with its record (the
    resolution is None where the name is not one)."""
    where = f"labels/{name}"
    try:
        bins = BinSpec.parse(name)  # the store's spelling of a resolution: labels/y8p4
    except ValueError as e:
        return None, [Defect(where, str(e))]
    ny, np_ = bins.ny, bins.np
    if not (ny <= MAX_BINS_PER_AXIS and np_ <= MAX_BINS_PER_AXIS):
        return None, [Defect(where, f"more than {MAX_BINS_PER_AXIS} bins on an axis")]
    try:
        spec = LabelSpec.model_validate(dict(arr.attrs))
    except ValueError as e:
        return None, [Defect(where, f"attributes are not a label spec: {e}")]
    out = []
    if (spec.name, spec.n_yaw, spec.n_pitch) != (name, ny, np_):
        out.append(
            Defect(
                where,
                f"attributes describe {spec.name} ({spec.n_yaw} yaw, {spec.n_pitch} "
                f"pitch bins), not {name}",
            )
        )
    ours = LabelSpec.of(bins)
    for key in ("pitch", "yaw", "yaw_convention", "bin_index"):
        if getattr(spec, key) != getattr(ours, key):
            out.append(
                Defect(
                    where, f"{key} is {getattr(spec, key)!r}, this code uses {getattr(ours, key)!r}"
                )
            )
    return bins, out


def _label_names(path: Path) -> list[str]:
    d = path / "labels"
    if not d.is_dir():
        return []
    return sorted(e.name for e in d.iterdir() if (e / "zarr.json").is_file())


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


def validate(
    path: str | Path,
    *,
    sample: int | None = 8,
    seed: int = 0,
    objects: Iterable[int] | None = None,
    meshes: bool = True,
) -> list[Defect]:
    """Every defect of the store at ``path`` (empty: the store is valid).

    Checks the root attributes (format version, conventions, intrinsics), every array's shape,
    dtype, shards and fill value, the object table, the done and failure records, and for each
    done object (or those in ``objects``): data present, finite, matching its done-record's
    hash, rigid poses, unit quaternions, points in front of the camera, ``views/grasps`` equal
    to ``inv(camera_pose) @ grasps/pose`` on ``sample`` views per object (None: all), and
    labels present and equal to the bins of ``views/grasps``, and a derived store's lineage
    (:func:`acbins.store.lineage.lineage_defects`); with ``meshes`` (and the store's source
    folder where it was), no camera inside its object's mesh. Raises
    :class:`~acbins.store.errors.StoreVersionError` for a store of a newer major format.
    """
    path = Path(path).absolute()
    try:
        attrs = load_attrs(path)
    except StoreVersionError:
        raise
    except StoreError as e:
        return [Defect("root", e.reason)]
    out = _root_defects(attrs)
    c = attrs.counts
    V = c.views
    version = parse_version(attrs.format_version)[:2]

    arrays: dict[str, zarr.Array] = {}
    specs: dict[str, layout.ArraySpec] = {}
    for spec in [
        *layout.object_arrays(c.objects),
        *layout.data_arrays(c.objects, V, c.grasps, c.points),
    ]:
        since = SINCE.get(spec.name)
        if since is not None and version < since and _zopen(path, spec.name) is None:
            continue  # an older store, made before this array existed
        arr, defects = _structure(path, spec, version)
        out += defects
        if arr is not None:
            arrays[spec.name] = arr
            specs[spec.name] = spec
    table = {}
    for n in (*layout.OBJECT_ARRAYS, "objects/scale", layout.OBJECT_SEED):
        if n in arrays:
            try:
                table[n] = read_rows(arrays[n], path, n, slice(None))
            except StoreError as e:
                out.append(Defect(n, e.reason))
    out += _objects_defects(table, attrs.settings.seed)
    ids = table.get("objects/id")

    done, defects = _record_defects(path, layout.DONE, DoneRecord, c.objects, ids)
    out += defects
    failed, defects = _record_defects(path, layout.FAILURES, FailureRecord, c.objects, ids)
    out += defects
    stale = sorted(set(done) & set(failed))
    if stale:
        out.append(Defect("failures", f"objects both done and failed: {_listed(stale)}"))

    def name_of(i: int) -> str:
        return f"{i} ({ids[i]})" if ids is not None else str(i)

    data_specs = {n: s for n, s in specs.items() if not n.startswith("objects/")}
    data_ok = all(n in data_specs for n in CORE)
    if not data_ok:
        out.append(
            Defect("views, grasps", "per-object data not checked: the arrays above are malformed")
        )
    chosen = set(done) if objects is None else set(done) & {int(i) for i in objects}

    label_dirs = set(_label_names(path))
    record_dirs = {
        p.name for p in (path / layout.DONE / "labels").glob("*") if (p / "zarr.json").is_file()
    }
    for name in sorted(record_dirs - label_dirs):
        out.append(Defect(f"done/labels/{name}", "label records without a labels array"))
    labels: list[tuple[BinSpec, zarr.Array, layout.ArraySpec, set[int]]] = []
    for name in sorted(label_dirs):
        aspec = layout.label_array(name, c.objects, V, c.grasps)
        arr, defects = _structure(path, aspec, version)
        out += defects
        if arr is None:
            continue
        bins, spec_defects = _label_spec_defects(name, arr)
        out += spec_defects
        if spec_defects or bins is None:
            continue
        ldone, defects = _record_defects(path, layout.DONE, DoneRecord, c.objects, ids, name)
        out += defects
        orphans = sorted(set(ldone) - set(done))
        if orphans:
            out.append(
                Defect(
                    aspec.name,
                    f"labels done for objects whose data are not done: {_listed(orphans)}",
                )
            )
        labels.append((bins, arr, aspec, set(ldone)))

    rng = np.random.default_rng(seed)
    sources = _source_files(path) if meshes else None
    for i in sorted(chosen):  # one object at a time: its data are read once
        g7 = None
        if data_ok:
            rec = records.get(path, layout.record_key(layout.DONE, i), DoneRecord)
            defects, g7 = _object_defects(
                path, i, name_of(i), arrays, data_specs, rec, V, c.points, sample, rng
            )
            out += defects
            gfile = None if sources is None or ids is None else sources.get(str(ids[i]))
            if gfile is not None and g7 is not None:
                cam = read_rows(arrays["views/camera_pose"], path, "views/camera_pose",
                                data_specs["views/camera_pose"].rows(i, V))
                out += _camera_defects(gfile, cam, name_of(i), i)
        for bins, arr, aspec, ldone in labels:
            if i in ldone:
                key = layout.record_key(layout.DONE, i, bins.name)
                rec = records.get(path, key, DoneRecord)
                out += _labels_defects(path, i, name_of(i), bins, arr, aspec, rec, g7, V)
    if attrs.lineage and data_ok:  # format 1.3: the steps that made a derived store
        out += [Defect(w, what) for w, what in lineage_defects(attrs, Store(path))]
    return out


def check_schemas(directory: str | Path) -> list[Defect]:
    """Defects of a ``schemas/`` folder: JSON Schema files missing, extra, or drifted from
    those the code's models generate (:func:`acbins.store.schema.json_schemas`)."""
    directory = Path(directory)
    want = json_schemas()
    have = {p.name: p for p in directory.glob("*.json")} if directory.is_dir() else {}
    out = []
    for name, text in want.items():
        where = f"{directory / name}"
        if name not in have:
            out.append(Defect(where, "missing; regenerate with acbins.store.write_json_schemas"))
        elif have[name].read_text(encoding="utf-8") != text:
            out.append(
                Defect(
                    where,
                    "drifted from the code's models; regenerate with "
                    "acbins.store.write_json_schemas",
                )
            )
    for name in sorted(set(have) - set(want)):
        out.append(Defect(f"{directory / name}", "not generated by the code's models"))
    return out


def format_report(defects: list[Defect]) -> str:
    """The defects as text, one per line."""
    return "\n".join(str(d) for d in defects)
