"""``acbins export``: one sample per view of a store, to WebDataset tars or Parquet files.

A sample is one view of a done object (views with no points are left out unless asked for):

=================  ==================  ====================================================
field              shape, dtype        meaning
=================  ==================  ====================================================
points             (n, 3) f4           the view's valid points, camera frame (OpenCV), m
camera_pose        (4, 4) f4           camera pose in the object frame: p_obj = T @ p_cam
grasps             (G, 7) f4           camera-frame grasps: translation (m), quaternion wxyz
success            (G,) bool           the source's success label of each grasp
labels_y{ny}p{np}  (G, 2) u1           ``[c_pitch, c_yaw]`` of each grasp (255: unlabelled)
meta (json)                            object index, id, category, split, mesh_sha256,
                                       scale, view, n_points
=================  ==================  ====================================================

Each split has its own folder of shards, numbered from 0 within it: ``train/`` and ``test/``
(a split with no done object has none). WebDataset: ``<split>/shard-000000.tar`` ... with
members ``<key>.points.npy``, ``<key>.camera_pose.npy``, ``<key>.grasps.npy``,
``<key>.success.npy``, ``<key>.labels_y8p4.npy``, ``<key>.json``, where ``<key>`` is
``<object index>_<view>`` (``000042_007``; object ids hold dots, which WebDataset would read as
the start of the extension). Parquet: ``<split>/shard-000000.parquet`` ..., one row per view, the
arrays as fixed-shape nested lists (``points``: n 3-lists, ``camera_pose``: 4 rows of 4,
``grasps``: G 7-lists, ``labels_*``: G 2-lists), the meta fields as columns. ``index.json``
lists the shards (split, file, objects, views), each split's shard pattern, and the store's
identity; ``README.md`` is a dataset card (fields, units, frames, the source's licence, how it
was made) whose ``configs`` let Hugging Face ``datasets.load_dataset(DIR, split="test")`` read
either format.

Shards of ``objects_per_shard`` objects are written one task each (through the caller's
``mapper``: this process or the Dask engine), into a folder built beside the output and
renamed into place when every shard is written.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tarfile
import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from acbins.bins import BinSpec
from acbins.curate.card import dataset_card
from acbins.curate.derive import Mapper, _read, local_mapper, written_path
from acbins.curate.errors import CurateError
from acbins.curate.formats import FORMATS
from acbins.curate.output import check_output
from acbins.outputs import remove_stale_work
from acbins.store.errors import StoreError, StoreWriteError, is_store_write_error
from acbins.store.layout import SPLITS
from acbins.store.lineage import store_identity
from acbins.store.lock import StoreLock, store_lock
from acbins.store.reader import Store

EXTENSIONS = {"webdataset": "tar", "parquet": "parquet"}
OBJECTS_PER_SHARD = 10  # ~1000 views, ~45 MB of tar at V=100, G=1000, N=1024
EXPORT_VERSION = "2.0.0"  # 2: a folder per split, camera_pose 4 x 4, the dataset card
_BLOCK = tarfile.BLOCKSIZE


@dataclass(frozen=True)
class ExportTask:
    """Write shard ``shard`` (objects ``indices`` of ``store``) into folder ``out``."""

    store: str
    out: str
    shard: int
    indices: tuple[int, ...]
    split: str
    specs: tuple[str, ...]
    format: str
    include_empty: bool


@dataclass
class ExportSummary:
    """What :func:`export_store` wrote."""

    path: Path
    format: str
    shards: int = 0
    objects: int = 0
    views: int = 0
    bytes: int = 0
    seconds: float = 0.0
    views_per_s: float = 0.0
    files: list[str] = field(default_factory=list)  # relative to ``path``: <split>/shard-...
    patterns: dict[str, str] = field(default_factory=dict)  # split -> its shards' pattern


_NPY_HEADERS: dict[tuple[str, tuple[int, ...]], bytes] = {}


def _npy(a: np.ndarray) -> bytes:
    """``a`` as ``.npy`` bytes (numpy's own header, made once per dtype and shape: building
    it was a third of a small array's cost)."""
    a = np.ascontiguousarray(a)
    key = (a.dtype.str, a.shape)
    head = _NPY_HEADERS.get(key)
    if head is None:
        buf = io.BytesIO()
        np.lib.format.write_array(buf, a, allow_pickle=False)
        head = _NPY_HEADERS[key] = buf.getvalue()[: -a.nbytes or None]
    return head + a.tobytes()


def _object_rows(st: Store, i: int, specs: Sequence[str]) -> dict[str, np.ndarray]:
    V = st.n_views
    d = {n: _read(st.path, n, i, V) for n in ("views/camera_pose", "views/points",
                                             "views/n_points", "views/grasps",
                                             "grasps/success")}
    for s in specs:
        d[f"labels/{s}"] = _read(st.path, f"labels/{s}", i, V)
    return d


def _meta(st: Store, i: int, v: int, n: int) -> dict[str, Any]:
    t = st.objects
    return {
        "object_index": i,
        "object_id": str(t.id[i]),
        "category": str(t.category[i]),
        "split": str(t.split[i]),
        "mesh_sha256": str(t.mesh_sha256[i]),
        "scale": float(t.scale[i]),
        "view": v,
        "n_points": n,
    }


class _Tar:
    """A POSIX (ustar) tar written member by member, straight to the file. The header of a
    member differs from the previous one only in its name, size and checksum, so it is a
    template with those three filled in (tarfile's ``TarInfo.tobuf`` took ~0.1 ms a member,
    more than the member's data; tests read the tars back with tarfile and webdataset)."""

    def __init__(self, f) -> None:
        self.f = f
        info = tarfile.TarInfo("x")
        info.mode = 0o644
        info.mtime = 0  # reproducible bytes
        self.template = bytearray(info.tobuf(tarfile.USTAR_FORMAT))
        self.template[0:100] = bytes(100)
        self.template[124:136] = bytes(12)
        self.template[148:156] = b" " * 8  # the checksum counts its own field as spaces
        self.base = sum(self.template)

    def add(self, name: str, data: bytes) -> None:
        raw = name.encode("ascii")
        if len(raw) > 100:
            raise ValueError(f"tar member name longer than 100 bytes: {name!r}")
        size = b"%011o\0" % len(data)
        h = bytearray(self.template)
        h[0 : len(raw)] = raw
        h[124:136] = size
        h[148:156] = b"%06o\0 " % (self.base + sum(raw) + sum(size))
        self.f.write(h)
        self.f.write(data)
        pad = -len(data) % _BLOCK
        if pad:
            self.f.write(b"\0" * pad)

    def close(self) -> None:
        self.f.write(b"\0" * (2 * _BLOCK))


def _webdataset_shard(st: Store, task: ExportTask, path: Path) -> int:
    n_views = 0
    with open(path, "wb") as f:
        tar = _Tar(f)
        for i in task.indices:
            d = _object_rows(st, i, task.specs)
            success = _npy(d["grasps/success"])
            for v in range(st.n_views):
                n = int(d["views/n_points"][v])
                if n == 0 and not task.include_empty:
                    continue
                key = f"{i:06d}_{v:03d}"
                tar.add(f"{key}.points.npy", _npy(d["views/points"][v, :n]))
                tar.add(f"{key}.camera_pose.npy", _npy(d["views/camera_pose"][v]))
                tar.add(f"{key}.grasps.npy", _npy(d["views/grasps"][v]))
                tar.add(f"{key}.success.npy", success)
                for s in task.specs:
                    tar.add(f"{key}.labels_{s}.npy", _npy(d[f"labels/{s}"][v]))
                tar.add(f"{key}.json", json.dumps(_meta(st, i, v, n)).encode())
                n_views += 1
        tar.close()
    return n_views


def _fixed(values, width: int):
    """Fixed-size lists of ``width`` over a numpy array (flattened) or an arrow array."""
    import pyarrow as pa

    flat = pa.array(values.reshape(-1)) if isinstance(values, np.ndarray) else values
    return pa.FixedSizeListArray.from_arrays(flat, width)


def _lists(flat_rows, offsets: np.ndarray):
    import pyarrow as pa

    return pa.ListArray.from_arrays(pa.array(offsets.astype(np.int32)), flat_rows)


def _parquet_shard(st: Store, task: ExportTask, path: Path) -> int:
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols: dict[str, list] = {
        k: [] for k in ("points", "n", "camera_pose", "grasps", "success", "meta")
    }
    labels: dict[str, list] = {s: [] for s in task.specs}
    for i in task.indices:
        d = _object_rows(st, i, task.specs)
        n = d["views/n_points"].astype(np.int64)
        views = np.flatnonzero(n > 0) if not task.include_empty else np.arange(st.n_views)
        for v in views:
            cols["points"].append(d["views/points"][v, : n[v]])
            cols["meta"].append(_meta(st, i, int(v), int(n[v])))
        cols["n"].append(n[views])
        cols["camera_pose"].append(d["views/camera_pose"][views])
        cols["grasps"].append(d["views/grasps"][views])
        cols["success"].append(np.broadcast_to(d["grasps/success"], (len(views), st.n_grasps)))
        for s in task.specs:
            labels[s].append(d[f"labels/{s}"][views])
    rows = len(cols["meta"])
    G = st.n_grasps
    per_view = np.arange(rows + 1, dtype=np.int64)
    n_all = np.concatenate(cols["n"]) if cols["n"] else np.zeros(0, np.int64)
    pts = np.concatenate(cols["points"]) if rows else np.zeros((0, 3), np.float32)
    table = {
        "object_index": pa.array([m["object_index"] for m in cols["meta"]], pa.int32()),
        "object_id": pa.array([m["object_id"] for m in cols["meta"]], pa.string()),
        "category": pa.array([m["category"] for m in cols["meta"]], pa.string()),
        "split": pa.array([m["split"] for m in cols["meta"]], pa.string()),
        "mesh_sha256": pa.array([m["mesh_sha256"] for m in cols["meta"]], pa.string()),
        "scale": pa.array([m["scale"] for m in cols["meta"]], pa.float64()),
        "view": pa.array([m["view"] for m in cols["meta"]], pa.int32()),
        "n_points": pa.array(n_all, pa.int32()),
        "points": _lists(_fixed(pts, 3), np.concatenate([[0], np.cumsum(n_all)])),
        "camera_pose": _fixed(_fixed(_cat(cols["camera_pose"], (4, 4), np.float32), 4), 4),
        "grasps": _lists(_fixed(_cat(cols["grasps"], (G, 7), np.float32), 7), per_view * G),
        "success": _lists(pa.array(_cat(cols["success"], (G,), bool).reshape(-1)), per_view * G),
    }
    for s in task.specs:
        table[f"labels_{s}"] = _lists(
            _fixed(_cat(labels[s], (G, 2), np.uint8), 2), per_view * G
        )
    # dictionaries for the strings only: trying them on the float lists cost a third of the
    # write for nothing (measured on rendered objects, 0.67 vs 0.46 s a 1000-view shard)
    strings = ["object_id", "category", "split", "mesh_sha256"]
    pq.write_table(pa.table(table), path, compression="zstd", use_dictionary=strings)
    return rows


def _cat(parts: list[np.ndarray], shape: tuple[int, ...], dtype) -> np.ndarray:
    if not parts:
        return np.zeros((0, *shape), dtype=dtype)
    return np.ascontiguousarray(np.concatenate(parts), dtype=dtype)


def shard_name(k: int, format: str) -> str:
    """The file name of shard ``k`` of a split."""
    return f"shard-{k:06d}.{EXTENSIONS[format]}"


def shard_pattern(split: str, n_shards: int, format: str) -> str:
    """The shards of ``split`` as one WebDataset / brace pattern, relative to the export
    folder: ``train/shard-000000.tar`` for one shard, ``train/shard-{000000..000003}.tar`` for
    four."""
    if n_shards < 1:
        raise ValueError(f"split {split!r} has no shard")
    if n_shards == 1:
        return f"{split}/{shard_name(0, format)}"
    return f"{split}/shard-{{{0:06d}..{n_shards - 1:06d}}}.{EXTENSIONS[format]}"


def export_shard(task: ExportTask) -> tuple[int, int, str]:
    """Write one shard; returns (views written, bytes, file name). Runs in a worker."""
    st = Store(task.store)
    name = f"{task.split}/{shard_name(task.shard, task.format)}"
    path = Path(task.out) / name
    write = _webdataset_shard if task.format == "webdataset" else _parquet_shard
    n = write(st, task, path)
    return n, path.stat().st_size, name


def export_store(
    store: str | Path,
    out: str | Path,
    *,
    format: str,
    specs: Sequence[BinSpec] | None = None,
    objects_per_shard: int = OBJECTS_PER_SHARD,
    include_empty: bool = False,
    mapper: Mapper | None = None,
) -> ExportSummary:
    """Export every view of the done objects of ``store`` to folder ``out`` in ``format``
    (``webdataset`` or ``parquet``), with the label resolutions ``specs`` (default: all the
    store has). Refuses (:class:`CurateError`) an existing output, an unknown format or
    resolution, and a store with no done object."""
    t0 = time.perf_counter()
    if format not in FORMATS:
        raise CurateError(f"--format must be one of {FORMATS}, got {format!r}")
    if objects_per_shard < 1:
        raise CurateError(f"objects per shard must be >= 1, got {objects_per_shard}")
    st = Store(store)
    out = check_output(out, [st.path])
    # the store's lock: no render, label or in-place split changes it mid-export; the
    # output's: one export builds it, and a killed one's work folder is removed
    with store_lock(st.path), StoreLock(out, what="export", recover=False):
        remove_stale_work(out, "exporting")
        if out.exists() or out.is_symlink():
            raise CurateError(f"{out}: the output exists; give a new path (nothing was written)")
        names = None if specs is None else [s.name for s in specs]
        return _export(Store(st.path), out, format, names, objects_per_shard, include_empty,
                       mapper, t0)


def _export(
    st: Store,
    out: Path,
    format: str,
    specs: Sequence[str] | None,
    objects_per_shard: int,
    include_empty: bool,
    mapper: Mapper | None,
    t0: float,
) -> ExportSummary:
    have = st.label_specs()
    specs = list(have if specs is None else specs)
    missing = [s for s in specs if s not in have]
    if missing:
        raise CurateError(f"{st.path}: no labels {missing}; the store has {have or 'none'}")
    done = np.flatnonzero(st.done)
    if done.size == 0:
        raise CurateError(f"{st.path}: no done object to export; nothing was written")
    mapper = mapper or local_mapper
    tmp = out.with_name(f".{out.name}.{uuid.uuid4().hex}.exporting")
    split = st.objects.split
    tasks = []
    for sp in SPLITS:
        of_split = done[np.array([str(split[i]) == sp for i in done], dtype=bool)]
        groups = [of_split[k : k + objects_per_shard]
                  for k in range(0, of_split.size, objects_per_shard)]
        tasks += [
            ExportTask(
                str(st.path), str(tmp), k, tuple(int(i) for i in g), sp, tuple(specs), format,
                include_empty,
            )
            for k, g in enumerate(groups)
        ]
    n_shards = {sp: sum(t.split == sp for t in tasks) for sp in SPLITS}
    patterns = {sp: shard_pattern(sp, n, format) for sp, n in n_shards.items() if n}
    summary = ExportSummary(
        out, format, shards=len(tasks), objects=int(done.size), patterns=patterns
    )
    try:
        tmp.mkdir()
        for sp in patterns:
            (tmp / sp).mkdir()
        results = mapper(export_shard, tasks)
        index = {
            "acbins_export": EXPORT_VERSION,
            "format": format,
            "store": str(st.path),
            "store_sha256": store_identity(st.path),
            "store_format_version": st.attrs.format_version,
            "label_specs": specs,
            "include_empty": include_empty,
            "frames": {
                "points": "camera (OpenCV), m",
                "camera_pose": "camera pose in the object frame: p_obj = T @ p_cam",
                "grasps": "camera frame: translation (m), quaternion w, x, y, z",
            },
            "splits": {
                sp: {
                    "pattern": patterns[sp],
                    "shards": n_shards[sp],
                    "objects": sum(len(t.indices) for t in tasks if t.split == sp),
                    "views": sum(r[0] for t, r in zip(tasks, results, strict=True)
                                 if t.split == sp),
                }
                for sp in patterns
            },
            "shards": [
                {"split": t.split, "file": name, "objects": list(t.indices), "views": n,
                 "bytes": size}
                for t, (n, size, name) in zip(tasks, results, strict=True)
            ],
        }
        (tmp / "index.json").write_text(json.dumps(index, indent=2) + "\n")
        (tmp / "README.md").write_text(dataset_card(st, index))
        os.rename(tmp, out)
    except OSError as e:
        if is_store_write_error(e):
            raise StoreWriteError(
                out,
                f"the export cannot be written ({e.strerror} while writing "
                f"{written_path(e, tmp, out)}); the partial "
                "export was removed: free space or make it writable, then run it again",
            ) from None
        raise StoreError(out, f"could not write the export: {e}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    summary.views = sum(r[0] for r in results)
    summary.bytes = sum(r[1] for r in results)
    summary.files = [r[2] for r in results]
    summary.seconds = time.perf_counter() - t0
    summary.views_per_s = summary.views / summary.seconds if summary.seconds else 0.0
    return summary
