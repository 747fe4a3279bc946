"""The three store-making operations: :func:`select_store`, :func:`split_store`,
:func:`merge_stores`. Each checks its input first and refuses (:class:`CurateError`) before
anything is written; each new store is built beside its place and renamed in
(:mod:`acbins.curate.derive`)."""

from __future__ import annotations

import os
import shutil
import uuid
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from acbins.bins import BinSpec
from acbins.curate import select as sel
from acbins.curate.derive import DeriveSummary, Mapper, Pick, derive_store
from acbins.curate.errors import CurateError
from acbins.curate.merge import plan_merge
from acbins.curate.output import check_output
from acbins.curate.split import make_split
from acbins.store.lock import store_lock
from acbins.store.reader import Store
from acbins.store.table import read_column


@dataclass
class SelectFilters:
    """The filters of ``acbins select`` (all that are given must hold).

    ``ids``: object ids or globs; ``categories``; ``split`` (train/test); ``exclude_failed``:
    drop objects whose render failed; ``min_points``: keep views with at least this many
    points; ``min_bins`` with ``bins`` (a labelled resolution, e.g. ``y8p4``): keep views
    whose successful grasps fall in at least this many bins; ``success``: keep objects whose
    fraction of successful grasps lies in ``[lo, hi]``."""

    ids: list[str] = field(default_factory=list)
    categories: list[str] = field(default_factory=list)
    split: str | None = None
    exclude_failed: bool = False
    min_points: int | None = None
    min_bins: int | None = None
    bins: str | None = None
    success: tuple[float, float] | None = None

    def given(self) -> dict[str, object]:
        """The filters that were given, JSON-ready (the lineage step's options)."""
        out = {}
        for k, v in asdict(self).items():
            if v in (None, [], False):
                continue
            out[k] = list(v) if isinstance(v, tuple) else v
        return out


def selection_of(store: Store, f: SelectFilters) -> sel.Selection:
    """The objects and views of ``store`` that the filters keep (reads the object table,
    ``views/n_points``, ``grasps/success`` and, for ``min_bins``, the labels)."""
    t = store.objects
    done = store.done
    O, V, G = store.n_objects, store.n_views, store.n_grasps  # noqa: E741
    obj: list[np.ndarray] = []
    view: list[np.ndarray] = []
    if f.ids:
        obj.append(sel.ids_mask(t.id, f.ids))
    if f.categories:
        obj.append(sel.categories_mask(t.category, f.categories))
    if f.split is not None:
        obj.append(sel.split_mask(t.split, f.split))
    if f.exclude_failed:
        failed = np.zeros(O, dtype=bool)
        failed[[i for i in store.failures if i < O]] = True
        obj.append(sel.not_failed_mask(failed & ~done))
    success = None
    if f.success is not None or f.min_bins is not None:
        success = read_column(store.path, "grasps/success").reshape(O, G)
    if f.success is not None:
        obj.append(sel.success_range_mask(success, *f.success) & done)
    if f.min_points is not None:
        n = read_column(store.path, "views/n_points").reshape(O, V)
        view.append(sel.min_points_mask(n, f.min_points))
    if f.min_bins is not None:
        if f.bins is None:
            raise CurateError("--min-bins needs the resolution (--ny and --np)")
        if f.min_bins < 1:
            raise CurateError(f"--min-bins must be >= 1, got {f.min_bins}")
        if f.bins not in store.label_specs():
            raise CurateError(
                f"{store.path}: no labels {f.bins}; the store has "
                f"{store.label_specs() or 'none'} (acbins label first)"
            )
        spec = BinSpec.parse(f.bins)
        labelled = store.labels_done(f.bins) & done
        m = np.zeros((O, V), dtype=bool)
        for i in np.flatnonzero(labelled):
            lab = store.labels(f.bins, int(i))
            m[i] = sel.bins_with_success(lab, success[i], spec) >= f.min_bins
        view.append(m)
    return sel.selection(obj, view, done, f.given())


def select_store(
    store: str | Path, out: str | Path, filters: SelectFilters, *, mapper: Mapper | None = None
) -> DeriveSummary:
    """A new store ``out`` holding what ``filters`` keep of ``store`` (see
    :mod:`acbins.curate.select`), with its lineage step."""
    st = Store(store)
    out = check_output(out, [st.path])
    s = selection_of(st, filters)
    kept = np.flatnonzero(s.objects)
    picks = [Pick(0, int(i)) for i in kept]
    views = None
    if s.views is not None:
        rows = {int(i): j for j, i in enumerate(kept)}
        views = {rows[int(i)]: s.views[i] for i in s.rewritten()}
    return derive_store(
        out,
        [st],
        picks,
        operation="select",
        options=s.filters,
        labels=st.label_specs(),
        views=views,
        mapper=mapper,
    )


def split_store(
    store: str | Path,
    *,
    test: float,
    by: str,
    seed: int,
    out: str | Path | None = None,
) -> DeriveSummary:
    """Give ``store`` a new deterministic train/test split (:mod:`acbins.curate.split`):
    as a new store ``out`` (shards linked, ``objects/split`` rewritten), or, without
    ``out``, in place (a new store built beside under the writer lock and swapped in)."""
    st = Store(store)
    split = make_split(st.objects.id.tolist(), st.objects.category.tolist(), test, by, seed)
    options = {"test": test, "by": by, "seed": seed}
    picks = [Pick(0, i) for i in range(st.n_objects)]
    labels = st.label_specs()
    if out is not None:
        out = check_output(out, [st.path])
        return derive_store(
            out, [st], picks, operation="split", options=options, labels=labels, split=split
        )
    with store_lock(st.path):
        st = Store(st.path)  # what the lock now protects
        new = st.path.with_name(f".{st.path.name}.{uuid.uuid4().hex}.split")
        summary = derive_store(
            new,
            [st],
            picks,
            operation="split",
            options={**options, "in_place": True},
            labels=labels,
            split=split,
            lineage_path=st.path,
        )
        old = st.path.with_name(f".{st.path.name}.{uuid.uuid4().hex}.replaced")
        try:
            os.rename(st.path, old)
            os.rename(new, st.path)
        except OSError:
            if old.exists() and not st.path.exists():
                os.rename(old, st.path)
            shutil.rmtree(new, ignore_errors=True)
            raise
        shutil.rmtree(old, ignore_errors=True)
    summary.path = st.path
    return summary


def merge_stores(
    stores: list[str | Path], out: str | Path, *, mapper: Mapper | None = None
) -> DeriveSummary:
    """Merge ``stores`` into a new store ``out`` (:mod:`acbins.curate.merge`): refused when
    their settings differ; duplicates kept once and reported in the summary's notes and the
    lineage step."""
    sts = [Store(p) for p in stores]
    out = check_output(out, [s.path for s in sts])
    plan = plan_merge(sts)
    return derive_store(
        out,
        sts,
        plan.picks,
        operation="merge",
        options={"inputs": [str(s.path) for s in sts]},
        labels=plan.labels,
        notes=plan.notes,
        mapper=mapper,
    )
