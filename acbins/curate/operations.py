"""The three store-making operations: :func:`select_store`, :func:`split_store`,
:func:`merge_stores`. Each checks its input first and refuses (:class:`CurateError`) before
anything is written; each new store is built beside its place and renamed in
(:mod:`acbins.curate.derive`)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from acbins.bins import BinSpec
from acbins.curate import qualities as qual
from acbins.curate import select as sel
from acbins.curate.derive import DeriveSummary, Mapper, Pick, derive_store, local_mapper
from acbins.curate.errors import CurateError
from acbins.curate.merge import plan_merge
from acbins.curate.output import check_output
from acbins.curate.split import make_split
from acbins.outputs import resolved
from acbins.seeds import Stream, rng_for
from acbins.store import swap
from acbins.store.errors import StoreError
from acbins.store.lock import store_lock
from acbins.store.reader import Store
from acbins.store.table import read_column


@contextlib.contextmanager
def parents_locked(paths: Sequence[str | Path]) -> Iterator[None]:
    """Hold the writer lock (:func:`acbins.store.lock.store_lock`) of every store in
    ``paths`` while a derived store is read from them, so no render, label or in-place split
    changes a parent mid-read; taken in sorted order of the resolved paths (two runs never
    wait on each other crosswise). The lock is exclusive (the lock module has no shared
    readers), so two curation runs on one parent also refuse each other
    (:class:`~acbins.store.errors.StoreLocked`, naming the holder)."""
    with contextlib.ExitStack() as stack:
        for p in sorted({Path(p).resolve() for p in paths}):
            stack.enter_context(store_lock(p))
        yield


@dataclass
class SelectFilters:
    """The filters of ``acbins select`` (all that are given must hold).

    ``ids``: object ids or globs; ``categories``; ``split`` (train/test); ``exclude_failed``:
    drop objects whose render failed; ``min_points``: keep views with at least this many
    points; ``min_bins`` with ``bins`` (a labelled resolution): keep views
    whose successful grasps fall in at least this many bins; ``success``: keep objects whose
    fraction of successful grasps lies in ``[lo, hi]``; ``judges`` (two or more quality names
    of the source's grasp files, e.g. ``("flex", "mujoco")``) with ``disagree``: keep only the
    grasps on which they agree (``exclude``) or only those on which they disagree (``keep``);
    each object's G grasps are then re-selected from the kept ones
    (:func:`acbins.curate.select.resample_grasps`)."""

    ids: list[str] = field(default_factory=list)
    categories: list[str] = field(default_factory=list)
    split: str | None = None
    exclude_failed: bool = False
    min_points: int | None = None
    min_bins: int | None = None
    bins: BinSpec | None = None
    success: tuple[float, float] | None = None
    judges: tuple[str, ...] | None = None
    disagree: str | None = None

    def given(self) -> dict[str, object]:
        """The filters that were given, JSON-ready (the lineage step's options)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v in (None, [], False):
                continue
            out[f.name] = list(v) if isinstance(v, tuple | list) else v
            if isinstance(v, BinSpec):
                out[f.name] = v.name  # as the store names it: labels/y8p4
        return out


def selection_of(store: Store, f: SelectFilters, mapper: Mapper | None = None) -> sel.Selection:
    """The objects, views and grasps of ``store`` that the filters keep (reads the object
    table, ``views/n_points``, ``grasps/success``, for ``min_bins`` the labels, and for
    ``judges`` the source's grasp files, one ``mapper`` task per object)."""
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
        spec = f.bins
        if spec.name not in store.label_specs():
            raise CurateError(
                f"{store.path}: no labels {spec.name}; the store has "
                f"{store.label_specs() or 'none'} (acbins label first)"
            )
        labelled = store.labels_done(spec.name) & done
        m = np.zeros((O, V), dtype=bool)
        for i in np.flatnonzero(labelled):
            lab = store.labels(spec.name, int(i))
            m[i] = sel.bins_with_success(lab, success[i], spec) >= f.min_bins
        view.append(m)
    grasp: list[np.ndarray] = []
    if (f.judges is None) != (f.disagree is None):
        raise CurateError("--judges and --disagree go together (e.g. --judges flex,mujoco "
                          "--disagree exclude)")
    if f.judges is not None:
        names = qual.parse_judges(f.judges)
        if f.disagree not in qual.DISAGREE:
            raise CurateError(f"--disagree must be one of {qual.DISAGREE}, got {f.disagree!r}")
        pre = np.ones(O, dtype=bool)
        for m in obj:
            pre &= m
        labels = qual.read_judge_labels(store, names, pre, mapper or local_mapper)
        grasp.append(qual.agreement_mask(labels, O, G, f.disagree))
    return sel.selection(obj, view, done, f.given(), grasp)


def grasp_picks(store: Store, s: sel.Selection) -> dict[int, np.ndarray]:
    """Object index -> the (G,) stored grasp slots it keeps, for each kept object of which a
    grasp filter dropped some (re-selected from the ``curate/grasps`` stream of the store's
    seed and the object id)."""
    if s.grasps is None:
        return {}
    O, G = store.n_objects, store.n_grasps  # noqa: E741
    try:
        source_index = read_column(store.path, "grasps/source_index").reshape(O, G)
    except StoreError:
        source_index = None  # format 1.0: slots are taken as distinct
    seed = store.attrs.settings.seed
    out = {}
    for i in np.flatnonzero(s.objects & ~s.grasps.all(axis=1)):
        rng = rng_for(Stream.CURATE_GRASPS, seed, str(store.objects.id[i]))
        si = None if source_index is None else source_index[i]
        out[int(i)] = sel.resample_grasps(s.grasps[i], si, G, rng)
    return out


def _grasp_note(store: Store, s: sel.Selection, picks: dict[int, np.ndarray]) -> list[str]:
    if s.grasps is None:
        return []
    kept = s.objects & store.done
    n_kept = int(s.grasps[kept].sum())
    return [
        f"grasp filter: {n_kept} of {int(kept.sum()) * store.n_grasps} stored grasps of the "
        f"kept objects passed; {len(picks)} objects had their {store.n_grasps} grasps "
        "re-selected from the passing ones (repeated to fill)"
    ]


def select_store(
    store: str | Path, out: str | Path, filters: SelectFilters, *, mapper: Mapper | None = None
) -> DeriveSummary:
    """A new store ``out`` holding what ``filters`` keep of ``store`` (see
    :mod:`acbins.curate.select`), with its lineage step."""
    st = Store(store)
    out = check_output(out, [st.path])
    with parents_locked([st.path]):
        st = Store(st.path)  # what the lock now protects
        s = selection_of(st, filters, mapper)
        kept = np.flatnonzero(s.objects)
        picks = [Pick(0, int(i)) for i in kept]
        rows = {int(i): j for j, i in enumerate(kept)}
        views = None
        if s.views is not None:
            views = {rows[int(i)]: s.views[i] for i in s.rewritten()}
        chosen = grasp_picks(st, s)
        return derive_store(
            out,
            [st],
            picks,
            operation="select",
            options=s.filters,
            labels=st.label_specs(),
            views=views,
            grasps={rows[i]: g for i, g in chosen.items()},
            notes=_grasp_note(st, s, chosen),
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
        with parents_locked([st.path]):
            return derive_store(
                out, [st], picks, operation="split", options=options, labels=labels, split=split
            )
    real = resolved(st.path)  # through a symlink: replace the store it names, keep the link
    with store_lock(real):  # taking it finishes an earlier, interrupted swap (store.swap)
        st = Store(real)  # what the lock now protects
        new = swap.work_path(real)
        summary = derive_store(
            new,
            [st],
            picks,
            operation="split",
            options={**options, "in_place": True},
            labels=labels,
            split=split,
            lineage_path=real,
        )
        try:
            swap.swap_in(new, real)
        except OSError:
            swap.recover(real)  # completes the swap or puts the old store back, and says so
            raise
    summary.path = Path(store).absolute()
    return summary


def merge_stores(
    stores: list[str | Path], out: str | Path, *, mapper: Mapper | None = None
) -> DeriveSummary:
    """Merge ``stores`` into a new store ``out`` (:mod:`acbins.curate.merge`): refused when
    their settings differ; duplicates kept once and reported in the summary's notes and the
    lineage step."""
    sts = [Store(p) for p in stores]
    out = check_output(out, [s.path for s in sts])
    with parents_locked([s.path for s in sts]):  # one lock per store, even if given twice
        sts = [Store(s.path) for s in sts]  # what the locks now protect
        plan = plan_merge(sts)  # refuses a store given twice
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
