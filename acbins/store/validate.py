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

from collections.abc import Iterable
from pathlib import Path

import numpy as np
import zarr

from acbins.bins import BinSpec
from acbins.store import layout, records
from acbins.store.check_arrays import _root_defects, _structure
from acbins.store.check_cameras import _camera_defects, _source_files
from acbins.store.check_data import _object_defects
from acbins.store.check_labels import (
    _label_names,
    _label_spec_defects,
    _labels_defects,
)
from acbins.store.check_records import _objects_defects, _record_defects
from acbins.store.defects import (
    CORE,
    SINCE,
    Defect,
    _listed,
    _zopen,
)
from acbins.store.errors import StoreError, StoreVersionError
from acbins.store.integrity import read_rows
from acbins.store.lineage import lineage_defects
from acbins.store.reader import Store, load_attrs
from acbins.store.schema import (
    DoneRecord,
    FailureRecord,
    json_schemas,
    parse_version,
)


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
