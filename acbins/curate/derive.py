"""Building a store from objects of other stores (the common part of select, split, merge).

Each object is exactly one shard file of every array (:mod:`acbins.store.layout`), named by
its chunk coordinates ``<array>/c/<object index>/0/...``. A derived store is therefore made by
writing each array's ``zarr.json`` with the new object count (the parent's metadata otherwise
unchanged: same codecs and chunks, so its shard files stay valid) and placing the parent's
shard file of object ``i`` at the new index ``j``: a hard link on the same file system (no
data copied; a 1000-object select takes seconds), a copy across file systems. Only what
changes is written: ``objects/split`` of a split, the ``views/points`` and
``views/n_points`` shards of an object whose views a filter drops, and every per-grasp shard
(``grasps/*``, ``views/grasps``, ``labels/*``) of an object whose grasps a filter re-selects
(:func:`rewrite_views`, one task per object, run through the caller's ``mapper``). Done and
failure records are copied with the new index (the arrays' hash in a done-record, and a
rewritten label resolution's, is recomputed where they changed).
Data and label shards are placed only for objects whose done-record commits them.

Hard links share their file with the parent. That is safe because acbins never rewrites a
committed shard in place: zarr and :class:`~acbins.store.shards.ShardFile` (atomic) replace a
file by renaming a new one over it, and ``acbins label --overwrite`` deletes the resolution
before labelling again; the one in-place writer (the labeller, ``atomic=False``) writes only
shards not yet committed, which are not linked.

The store is built beside its final place (``.<name>.<random>.creating``) and renamed into it
only when complete, so a crash or a full disk never leaves a half-made store that looks
finished; on a store write error (full or read-only disk) the partial build is removed and a
:class:`~acbins.store.errors.StoreWriteError` says so.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import zarr
from zarr.storage import LocalStore

import acbins
from acbins.outputs import remove_stale_work
from acbins.store import integrity, layout, records
from acbins.store.defects import CORE
from acbins.store.errors import StoreError, StoreWriteError, is_store_write_error
from acbins.store.lineage import store_counts, store_identity, sum_counts
from acbins.store.lock import StoreLock
from acbins.store.reader import Store
from acbins.store.schema import (
    FORMAT_VERSION,
    Counts,
    DoneRecord,
    LineageCounts,
    LineageParent,
    LineageStep,
    RootAttrs,
)
from acbins.store.shards import ShardFile
from acbins.store.table import read_column
from acbins.store.writer import create_array

T = TypeVar("T")
R = TypeVar("R")
Mapper = Callable[[Callable[[T], R], list[T]], list[R]]

OBJECT_NAMES = (*layout.OBJECT_ARRAYS, "objects/scale", layout.OBJECT_SEED)
# Data arrays beyond validate.CORE (the order the writer hashes them for the done-record) that
# later minor versions added (hashed when their shard exists).
LATER = ("grasps/source_index",)
GROUPS = ("objects", "grasps", "views", "labels")
# errnos of os.link that mean "no hard links here": copy instead
_NO_LINK = frozenset({errno.EXDEV, errno.EPERM, errno.EMLINK, errno.ENOTSUP, errno.EOPNOTSUPP})


def local_mapper(fn: Callable[[T], R], items: list[T]) -> list[R]:
    """Run ``fn`` over ``items`` in this process (the default mapper)."""
    return [fn(x) for x in items]


@dataclass(frozen=True)
class Pick:
    """Object ``index`` of parent ``parent`` (its position in the parents' list)."""

    parent: int
    index: int


@dataclass
class DeriveSummary:
    """What :func:`derive_store` made: the store, its objects, the shard files linked and
    copied, the objects rewritten, and the seconds it took."""

    path: Path
    objects: int
    linked: int = 0
    copied: int = 0
    rewritten: int = 0
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)
    step: LineageStep | None = None


@dataclass(frozen=True)
class RewriteTask:
    """Empty the views of parent object ``index`` where ``keep`` is False and, with ``grasps``
    (G parent grasp slots, repeats allowed), re-index its grasps to those slots, into object
    ``new_index`` of the store being built at ``out``; ``labels``: the label resolutions
    committed for the object (re-indexed with its grasps)."""

    parent: str
    index: int
    out: str
    new_index: int
    keep: tuple[bool, ...]
    grasps: tuple[int, ...] | None = None
    labels: tuple[str, ...] = ()


# what a grasp re-selection rewrites: per-grasp arrays, object rows (axis 0) or view rows (axis 1)
GRASP_ROWS = ("grasps/pose", "grasps/success", "grasps/source_index")
GRASP_COLUMNS = ("views/grasps",)


def _read(root: Path, name: str, i: int, n_views: int) -> np.ndarray:
    """Object ``i``'s block of array ``name`` (its V rows, or its one row for ``grasps/*``)."""
    sf = ShardFile.open(root, name)
    per_view = name.startswith(("views/", "labels/"))
    if sf is not None:
        block = sf.read((i,) + (0,) * (len(sf.shape) - 1))
        return block if per_view else block[0]
    arr = zarr.open_array(LocalStore(root, read_only=True), path=name, mode="r")
    return arr[i * n_views : (i + 1) * n_views] if per_view else arr[i]


def _write(root: Path, name: str, j: int, data: np.ndarray) -> None:
    sf = ShardFile.open(root, name)
    if sf is not None:
        sf.write((j,) + (0,) * (len(sf.shape) - 1), data)
        return
    arr = zarr.open_array(LocalStore(root), path=name, mode="r+")
    n = data.shape[0]
    arr[j * n : (j + 1) * n] = data


def _shard_rel(name: str, ndim: int, i: int) -> str:
    return "/".join([name, "c", str(int(i))] + ["0"] * (ndim - 1))


def rewrite_views(task: RewriteTask) -> tuple[str, dict[str, str]]:
    """Write object ``task.new_index``'s changed shards: ``views/points`` (dropped views
    cleared) and ``views/n_points`` (0 for dropped views) when a view is dropped; with
    ``task.grasps``, every per-grasp array (``grasps/pose``, ``grasps/success``,
    ``grasps/source_index``, ``views/grasps`` and ``labels/*``) at those parent slots (labels
    re-indexed: the same values the label kernel computes from the re-indexed camera-frame
    grasps). Returns the done-record hash of its arrays as the writer computes it, and each
    rewritten label resolution's hash as the labeller computes it. Runs in a worker: takes
    paths, reads one object."""
    src, out = Path(task.parent), Path(task.out)
    n_views = len(task.keep)
    keep = np.asarray(task.keep, dtype=bool)
    data = {n: _read(src, n, task.index, n_views) for n in CORE}
    later = {}
    for name in LATER:
        meta = src / name / "zarr.json"
        if meta.is_file():
            ndim = len(json.loads(meta.read_bytes())["shape"])
            if (src / _shard_rel(name, ndim, task.index)).is_file():
                later[name] = _read(src, name, task.index, n_views)
    if not keep.all():
        points = data["views/points"].copy()
        points[~keep] = 0.0
        n_points = np.where(keep, data["views/n_points"], 0).astype(data["views/n_points"].dtype)
        data["views/points"], data["views/n_points"] = points, n_points
        _write(out, "views/points", task.new_index, points)
        _write(out, "views/n_points", task.new_index, n_points)
    label_digests: dict[str, str] = {}
    if task.grasps is not None:
        rows = np.asarray(task.grasps, dtype=np.int64)
        for name in GRASP_ROWS:
            arrays = later if name in LATER else data
            if name in arrays:
                arrays[name] = np.ascontiguousarray(arrays[name][rows])
                _write(out, name, task.new_index, arrays[name][None])
        for name in GRASP_COLUMNS:
            data[name] = np.ascontiguousarray(data[name][:, rows])
            _write(out, name, task.new_index, data[name])
        for spec in task.labels:
            name = f"labels/{spec}"
            lab = np.ascontiguousarray(_read(src, name, task.index, n_views)[:, rows])
            _write(out, name, task.new_index, lab)
            label_digests[spec] = integrity.data_digest([lab])
    hashed = [data[n] for n in CORE] + list(later.values())
    return integrity.data_digest(hashed), label_digests


class _Placer:
    """Hard-links files, switching to copies once the file system refuses a link."""

    def __init__(self) -> None:
        self.linked = 0
        self.copied = 0
        self.copy = False
        self.dirs: set[str] = set()

    def place(self, src: str, dst: str) -> None:
        d = os.path.dirname(dst)
        if d not in self.dirs:
            os.makedirs(d, exist_ok=True)
            self.dirs.add(d)
        if not self.copy:
            try:
                os.link(src, dst)
                self.linked += 1
                return
            except OSError as e:
                if e.errno not in _NO_LINK:
                    raise
                self.copy = True
        shutil.copyfile(src, dst)
        self.copied += 1


def _array_names(store: Store, labels: Sequence[str]) -> list[str]:
    present = [
        n for n in (*OBJECT_NAMES, *CORE, *LATER) if (store.path / n / "zarr.json").is_file()
    ]  # objects/seed (1.3) and grasps/source_index (1.1): where the parent's format has them
    return [*present, *(f"labels/{s}" for s in labels)]


def array_meta(path: Path, name: str) -> dict[str, Any]:
    """The array's ``zarr.json`` as a dict."""
    try:
        return json.loads((path / name / "zarr.json").read_bytes())
    except FileNotFoundError:
        raise StoreError(path, f"array {name} is missing") from None


def _parent_entry(store: Store, counts: LineageCounts) -> LineageParent:
    return LineageParent(
        path=str(store.path),
        sha256=store_identity(store.path),
        format_version=store.attrs.format_version,
        created=store.attrs.created,
        counts=counts,
    )


def _n_points(store: Store) -> np.ndarray:
    return read_column(store.path, "views/n_points").reshape(store.n_objects, store.n_views)


def _failed(store: Store) -> np.ndarray:
    m = np.zeros(store.n_objects, dtype=bool)
    m[[i for i in store.failures if i < store.n_objects]] = True
    return m & ~store.done


def derive_store(
    out: str | Path,
    parents: Sequence[Store],
    picks: Sequence[Pick],
    *,
    operation: str,
    options: dict[str, Any],
    labels: Sequence[str],
    split: np.ndarray | None = None,
    views: dict[int, np.ndarray] | None = None,
    grasps: dict[int, np.ndarray] | None = None,
    notes: Sequence[str] = (),
    mapper: Mapper | None = None,
    lineage_path: str | Path | None = None,
) -> DeriveSummary:
    """Build the store ``out`` holding ``picks`` (in that order) of ``parents`` and the label
    resolutions ``labels``; ``split`` (one entry per pick) replaces ``objects/split``;
    ``views`` maps a pick's position to its (V,) kept views (others: all kept); ``grasps``
    maps a pick's position to the (G,) parent grasp slots it holds (others: as they are).
    Records the lineage step ``operation`` with ``options`` and ``notes``. ``out`` must not
    exist (the caller checked it); ``lineage_path``: the path recorded for a single parent, if
    not its own (an in-place split records the store it replaces). Parents must share settings and
    array layouts (:mod:`acbins.curate.merge` checks that for several)."""
    t0 = time.perf_counter()
    out = Path(out).absolute()
    mapper = mapper or local_mapper
    views = dict(views or {})
    grasps = dict(grasps or {})
    first = parents[0]
    V = first.n_views
    now = datetime.now(UTC)

    # -- the lineage step, from the plan: what the new store will hold ------------------------
    n_pts = [_n_points(p) for p in parents]
    done = [p.done for p in parents]
    failed = [_failed(p) for p in parents]
    before = [store_counts(p, n) for p, n in zip(parents, n_pts, strict=True)]
    after_done = after_failed = with_points = 0
    for j, pk in enumerate(picks):
        if done[pk.parent][pk.index]:
            after_done += 1
            keep = views.get(j)
            row = n_pts[pk.parent][pk.index] > 0
            with_points += int((row & keep).sum() if keep is not None else row.sum())
        elif failed[pk.parent][pk.index]:
            after_failed += 1
    counts_after = LineageCounts(
        objects=len(picks),
        done=after_done,
        failed=after_failed,
        views=after_done * V,
        views_with_points=with_points,
    )
    entries = [_parent_entry(p, c) for p, c in zip(parents, before, strict=True)]
    if lineage_path is not None and len(entries) == 1:
        entries = [entries[0].model_copy(update={"path": str(Path(lineage_path).absolute())})]
    step = LineageStep(
        operation=operation,
        options=options,
        parents=entries,
        counts_before=sum_counts(before),
        counts_after=counts_after,
        notes=list(notes),
        code_version=acbins.__version__,
        time=now,
    )
    lineage = [s for p in parents for s in (p.attrs.lineage or [])] + [step]
    sources = {json.dumps(p.attrs.model_dump(mode="json")["source"]) for p in parents}
    attrs = RootAttrs(
        format_version=FORMAT_VERSION,
        conventions=first.attrs.conventions,
        intrinsics=first.attrs.intrinsics,
        settings=first.attrs.settings,
        source=first.attrs.source if len(sources) == 1 else None,
        code_version=acbins.__version__,
        counts=Counts(
            objects=len(picks),
            views=V,
            grasps=first.n_grasps,
            points=first.n_points,
        ),
        created=now,
        lineage=lineage,
    )

    refuse_corrupt(parents, picks, done)  # before anything is made
    summary = DeriveSummary(out, len(picks), notes=list(notes), step=step)
    # the output's own lock: one command builds it, and a killed one's work folder is removed
    with StoreLock(out, what="new store", recover=False):
        gone = remove_stale_work(out, "creating")
        if gone:
            summary.notes.append(f"removed {len(gone)} work folder(s) a killed command left "
                                 f"beside the output ({', '.join(gone)})")
        if out.exists() or out.is_symlink():
            raise StoreError(out, "the output exists (made meanwhile by another command); "
                             "nothing was written")
        tmp = out.with_name(f".{out.name}.{uuid.uuid4().hex}.creating")
        try:
            _build(tmp, attrs, parents, done, picks, labels, split, views, grasps, mapper,
                   summary)
            os.rename(tmp, out)
        except OSError as e:
            if is_store_write_error(e):
                raise StoreWriteError(
                    out,
                    f"the new store cannot be written ({e.strerror} while writing "
                    f"{written_path(e, tmp, out)}); the partial build was removed and nothing "
                    "is left at this path: free space or make it writable, then run the "
                    "command again",
                ) from None
            raise StoreError(out, f"could not build the store: {e}") from None
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    summary.seconds = time.perf_counter() - t0
    return summary


def written_path(e: OSError, tmp: Path, out: Path) -> str:
    """The output file an ``OSError`` was raised for, as it would be named in ``out`` (a link
    or copy names the parent's file first and the output's second: the output's is the one
    that could not be written), else ``out`` itself."""
    for name in (getattr(e, "filename2", None), e.filename):
        if name is None:
            continue
        p = Path(os.fsdecode(name)).absolute()
        if p.is_relative_to(tmp):
            return str(out / p.relative_to(tmp))
        if p.is_relative_to(out):
            return str(p)
    return str(out)


def refuse_corrupt(
    parents: Sequence[Store], picks: Sequence[Pick], done: Sequence[np.ndarray]
) -> None:
    """Raise :class:`StoreError` naming the file when a shard of a done object to be placed in
    the new store is not what its parent's done-record lists (size and crc32c: one read of
    each file, no decoding), so that a corrupt shard is never linked into a new store that
    would look sound. Records of formats before 1.3 list no files and are not checked."""
    for pk in picks:
        parent = parents[pk.parent]
        if not done[pk.parent][pk.index]:
            continue
        rec = records.get(parent.path, layout.record_key(layout.DONE, pk.index), DoneRecord)
        problem = None if rec is None else integrity.check_files(parent.path, rec, deep=True)
        if problem is not None:
            oid = parent.objects.id[pk.index]
            raise StoreError(
                parent.path,
                f"object {pk.index} ({oid}) is corrupt: {problem}; refusing to link it into a "
                "new store (nothing was written). `acbins validate` lists what is broken; a "
                "re-run of `acbins render` redoes it, or leave the object out (--ids)",
            )


def _build(
    tmp: Path,
    attrs: RootAttrs,
    parents: Sequence[Store],
    done: Sequence[np.ndarray],
    picks: Sequence[Pick],
    labels: Sequence[str],
    split: np.ndarray | None,
    views: dict[int, np.ndarray],
    grasps: dict[int, np.ndarray],
    mapper: Mapper,
    summary: DeriveSummary,
) -> None:
    first = parents[0]
    O, V = len(picks), first.n_views  # noqa: E741 - DESIGN.md's names
    tmp.mkdir()
    records.atomic_write(
        tmp / "zarr.json", records.group_document(attrs.model_dump(mode="json")), durable=False
    )
    for g in GROUPS:
        records.ensure_group(tmp, g)
    for kind in (layout.DONE, layout.FAILURES):
        records.ensure_group(tmp, f"{kind}/labels")
        for s in labels:
            records.ensure_group(tmp, layout.record_dir(kind, s))

    # -- array metadata: the parent's, with the new leading size -------------------------------
    names = _array_names(first, labels)
    ndim: dict[str, int] = {}
    for name in names:
        meta = array_meta(first.path, name)
        per_view = name.startswith(("views/", "labels/"))
        meta["shape"] = [O * V if per_view else O, *meta["shape"][1:]]
        ndim[name] = len(meta["shape"])
        p = tmp / name / "zarr.json"
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(meta, indent=2) + "\n")
    missing = [
        s
        for s in layout.data_arrays(O, V, first.n_grasps, first.n_points)
        if s.name not in ndim
    ]
    if missing:  # an older parent without an array later versions added: create it empty
        root = zarr.open_group(LocalStore(tmp), mode="r+")
        for s in missing:
            create_array(root, s)  # the writer's codecs (crc32c included), not a copy

    # -- shard files: linked (or copied); rewritten where views are dropped ---------------------
    placer = _Placer()
    linked_names = [n for n in names if not (split is not None and n == "objects/split")]
    view_names = {"views/points", "views/n_points"}
    grasp_names = {*GRASP_ROWS, *GRASP_COLUMNS}
    committed: dict[int, tuple[str, ...]] = {}  # pick position -> its committed label specs
    object_names = [n for n in linked_names if n.startswith("objects/")]
    data_names = [n for n in linked_names if n.startswith(("grasps/", "views/"))]
    label_names = [n for n in linked_names if n.startswith("labels/")]
    for j, pk in enumerate(picks):
        src = str(parents[pk.parent].path)
        # data and labels only where a done-record commits them: a shard without one may be
        # partial, and the labeller rewrites such a shard in place (a hard link would share it)
        chosen = list(object_names)
        if done[pk.parent][pk.index]:
            chosen += data_names
            have = [
                n
                for n in label_names
                if os.path.isfile(
                    os.path.join(
                        src, layout.record_key(layout.DONE, pk.index, n[7:]), "zarr.json"
                    )
                )
            ]
            chosen += have
            committed[j] = tuple(n[7:] for n in have)
        for name in chosen:
            if j in views and name in view_names:
                continue  # written by the rewrite
            if j in grasps and (name in grasp_names or name.startswith("labels/")):
                continue
            rel_src = _shard_rel(name, ndim[name], pk.index)
            s = os.path.join(src, rel_src)
            if os.path.isfile(s):  # absent: only the fill value (zarr writes no such chunk)
                placer.place(s, os.path.join(tmp, _shard_rel(name, ndim[name], j)))
    summary.linked, summary.copied = placer.linked, placer.copied
    if split is not None:
        arr = zarr.open_array(LocalStore(tmp), path="objects/split", mode="r+")
        arr[:] = np.array([str(x) for x in split], dtype=np.dtypes.StringDType())

    all_views = (True,) * V
    tasks = [
        RewriteTask(
            str(parents[picks[j].parent].path),
            picks[j].index,
            str(tmp),
            j,
            tuple(bool(x) for x in views[j]) if j in views else all_views,
            tuple(int(g) for g in grasps[j]) if j in grasps else None,
            committed.get(j, ()) if j in grasps else (),
        )
        for j in sorted(set(views) | set(grasps))
        if done[picks[j].parent][picks[j].index]
    ]
    results = dict(zip((t.new_index for t in tasks), mapper(rewrite_views, tasks), strict=True))
    digests = {j: r[0] for j, r in results.items()}
    label_digests = {j: r[1] for j, r in results.items()}
    summary.rewritten = len(digests)

    # -- records, with the new index -----------------------------------------------------------
    specs: list[str | None] = [None, *labels]
    for j, pk in enumerate(picks):
        src = parents[pk.parent].path
        for kind in (layout.DONE, layout.FAILURES):
            for spec in specs:
                key = layout.record_key(kind, pk.index, spec)
                try:
                    doc = json.loads((src / key / "zarr.json").read_bytes())
                except FileNotFoundError:
                    continue
                rec = dict(doc["attributes"], index=j)
                if kind == layout.DONE and spec is not None and spec in label_digests.get(j, {}):
                    rec["sha256"] = label_digests[j][spec]
                if kind == layout.DONE and spec is None and j in digests:
                    rec["sha256"] = digests[j]
                    if rec.get("files"):  # format 1.3: the rewritten shards' sizes and crc32c
                        rec["files"] = integrity.digest_files(
                            integrity.data_shard_paths(tmp, j, list(rec["files"]))
                        )
                records.atomic_write(
                    tmp / layout.record_key(kind, j, spec) / "zarr.json",
                    records.group_document(rec),
                    durable=False,  # the store appears only by the rename after everything
                )
