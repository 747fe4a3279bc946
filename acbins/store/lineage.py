"""A store's identity and counts, and the checks of its lineage (format 1.3, DESIGN.md
"Contracts for the newer work").

A derived store (``acbins select``, ``split``, ``merge``) records in its root attributes the
steps that made it (:class:`~acbins.store.schema.LineageStep`). Each step names its parents by
path and by :func:`store_identity`, a hash over what the parent *is* (its root attributes and
its done-records, which carry the hash of every object's arrays), so a later reader can tell
whether a parent at that path is still the store the step read.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from acbins.store import layout, records
from acbins.store.reader import Store
from acbins.store.schema import LINEAGE_SINCE, LineageCounts, RootAttrs, parse_version
from acbins.store.table import read_column


def store_identity(path: str | Path) -> str:
    """sha256 over the store's root ``zarr.json`` and its data and label done-records (their
    file bytes, in index order): equal for two stores holding the same data, described alike."""
    path = Path(path).absolute()
    h = hashlib.sha256()
    h.update((path / "zarr.json").read_bytes())
    dirs = [layout.record_dir(layout.DONE)]
    labels = path / layout.DONE / "labels"
    if labels.is_dir():
        dirs += sorted(
            layout.record_dir(layout.DONE, p.name) for p in labels.iterdir() if p.is_dir()
        )
    for d in dirs:
        h.update(d.encode())
        spec = None if d == layout.DONE else d.rsplit("/", 1)[1]
        for i in records.indices(path, layout.DONE, spec):
            key = layout.record_key(layout.DONE, i, spec)
            h.update(key.encode())
            h.update((path / key / "zarr.json").read_bytes())
    return h.hexdigest()


def store_counts(store: Store, n_points: np.ndarray | None = None) -> LineageCounts:
    """The store's :class:`LineageCounts`; ``n_points`` (O, V), if the caller has it."""
    done = store.done
    failed = np.zeros_like(done)
    failed[[i for i in store.failures if i < store.n_objects]] = True
    if n_points is None:
        n_points = read_column(store.path, "views/n_points").reshape(
            store.n_objects, store.n_views
        )
    return LineageCounts(
        objects=store.n_objects,
        done=int(done.sum()),
        failed=int((failed & ~done).sum()),
        views=int(done.sum()) * store.n_views,
        views_with_points=int((n_points[done] > 0).sum()),
    )


def sum_counts(counts: list[LineageCounts]) -> LineageCounts:
    """Field-wise sum (the parents' counts of a merge)."""
    return LineageCounts(
        **{f: sum(getattr(c, f) for c in counts) for f in LineageCounts.model_fields}
    )


def lineage_defects(attrs: RootAttrs, store: Store) -> list[tuple[str, str]]:
    """``(where, what)`` for everything wrong with the store's lineage: one in a store of a
    format before :data:`LINEAGE_SINCE`, a step whose ``counts_before`` is not its parents'
    summed counts, a step dated after the store's creation, and a last step
    whose ``counts_after`` is not what the store holds."""
    steps = attrs.lineage
    if not steps:
        return []
    out = []
    if parse_version(attrs.format_version)[:2] < LINEAGE_SINCE:
        out.append(
            (
                "root lineage",
                f"format {attrs.format_version} has no lineage (it came in "
                f"{LINEAGE_SINCE[0]}.{LINEAGE_SINCE[1]})",
            )
        )
    for k, step in enumerate(steps):
        where = f"root lineage step {k} ({step.operation})"
        summed = sum_counts([p.counts for p in step.parents])
        if summed != step.counts_before:
            out.append(
                (where, f"counts_before {_c(step.counts_before)} are not its parents' "
                        f"summed counts {_c(summed)}")
            )
        if step.time > attrs.created:
            out.append((where, f"ran at {step.time}, after the store was created"))
    have = store_counts(store)
    if steps[-1].counts_after != have:
        out.append(
            (
                f"root lineage step {len(steps) - 1} ({steps[-1].operation})",
                f"counts_after {_c(steps[-1].counts_after)} differ from the store's "
                f"{_c(have)}",
            )
        )
    return out


def _c(c: LineageCounts) -> str:
    return json.dumps(c.model_dump(), separators=(",", ":"))
