"""The filters of ``acbins select``: pure functions over a store's object table and its
per-object and per-view arrays, each giving a boolean mask (objects ``(O,)`` or views
``(O, V)``); :func:`selection` combines them.

A store keeps V views per object (the layout's shard is V rows), so a view filter cannot
shorten one object's views: a view it drops is *emptied* (its points cleared and ``n_points``
set to 0; its camera pose and camera-frame grasps stay), which every reader already skips, as
it skips a view that missed the object. An object left with no kept view is dropped.

Likewise a store keeps G grasps per object, so a grasp filter (``(O, G)`` over the stored grasp
slots) *re-selects* G grasps from the kept ones (:func:`resample_grasps`), repeating them to
fill as the render stage does when a source file holds fewer than G; an object left with no
kept grasp is dropped.
"""

from __future__ import annotations

import fnmatch
import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from acbins.bins import BinSpec
from acbins.curate.errors import CurateError
from acbins.store import layout

_GLOB_CHARS = re.compile(r"[*?\[]")


def _check_glob(pattern: str) -> None:
    """Refuse patterns fnmatch would silently read as something else: empty ones, and
    brackets that do not close (fnmatch matches an unclosed ``[`` literally)."""
    if not pattern:
        raise CurateError("an empty id pattern")
    i = 0
    while i < len(pattern):
        if pattern[i] == "[":
            j = i + 1
            if j < len(pattern) and pattern[j] == "!":
                j += 1
            if j < len(pattern) and pattern[j] == "]":
                j += 1
            close = pattern.find("]", j)
            if close < 0:
                raise CurateError(
                    f"malformed glob {pattern!r}: the '[' at position {i} is never closed"
                )
            i = close + 1
            continue
        if pattern[i] == "]":
            raise CurateError(f"malformed glob {pattern!r}: ']' at position {i} opens nothing")
        i += 1


def ids_mask(ids: np.ndarray, patterns: Sequence[str]) -> np.ndarray:
    """(O,) bool: objects whose id equals one of ``patterns`` or matches it as a glob
    (``fnmatch``, case-sensitive). A malformed glob, or one that matches no id, is refused."""
    ids = np.asarray([str(x) for x in ids])
    keep = np.zeros(len(ids), dtype=bool)
    for p in patterns:
        _check_glob(p)
        if _GLOB_CHARS.search(p):
            rx = re.compile(fnmatch.translate(p))
            hit = np.fromiter((rx.match(s) is not None for s in ids), bool, len(ids))
        else:
            hit = ids == p
        if not hit.any():
            raise CurateError(f"--id {p!r} matches no object id in the store")
        keep |= hit
    return keep


def categories_mask(categories: np.ndarray, wanted: Sequence[str]) -> np.ndarray:
    """(O,) bool: objects of one of the ``wanted`` categories; an unknown category is refused
    (naming the store's)."""
    categories = np.asarray([str(c) for c in categories])
    have = set(categories.tolist())
    unknown = sorted(set(wanted) - have)
    if unknown:
        raise CurateError(
            f"unknown categories {unknown}; the store has {sorted(have) or 'none'}"
        )
    return np.isin(categories, list(wanted))


def split_mask(split: np.ndarray, wanted: str) -> np.ndarray:
    """(O,) bool: objects of split ``wanted`` (``train`` or ``test``)."""
    if wanted not in layout.SPLITS:
        raise CurateError(f"split must be one of {layout.SPLITS}, got {wanted!r}")
    return np.asarray([str(s) for s in split]) == wanted


def not_failed_mask(failed: np.ndarray) -> np.ndarray:
    """(O,) bool: objects without a failure record (``failed``: (O,) bool, failed and not
    done)."""
    return ~np.asarray(failed, dtype=bool)


def success_range_mask(success: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(O,) bool: objects whose fraction of successful grasps (``success``: (O, G) bool) lies
    in ``[lo, hi]``."""
    if not 0.0 <= lo <= hi <= 1.0:
        raise CurateError(f"success range must satisfy 0 <= lo <= hi <= 1, got [{lo}, {hi}]")
    frac = np.asarray(success, dtype=bool).mean(axis=1)
    return (frac >= lo) & (frac <= hi)


def min_points_mask(n_points: np.ndarray, minimum: int) -> np.ndarray:
    """(O, V) bool: views with at least ``minimum`` points (``n_points``: (O, V))."""
    if minimum < 1:
        raise CurateError(f"--min-points must be >= 1, got {minimum}")
    return np.asarray(n_points) >= minimum


def bins_with_success(labels: np.ndarray, success: np.ndarray, spec: BinSpec) -> np.ndarray:
    """(V,) int: for one object, the number of ``spec`` bins that hold at least one successful
    grasp in each view (``labels``: (V, G, 2) ``[c_pitch, c_yaw]``, ``success``: (G,) bool).
    Unwritten labels (255) are in no bin."""
    lab = np.asarray(labels).astype(np.int64)
    ok = (lab[..., 0] < spec.np) & (lab[..., 1] < spec.ny)
    flat = np.where(ok, lab[..., 0] * spec.ny + lab[..., 1], spec.n_bins)[:, np.asarray(success)]
    V = lab.shape[0]
    occupied = np.zeros((V, spec.n_bins + 1), dtype=bool)
    occupied[np.arange(V)[:, None], flat] = True
    return occupied[:, : spec.n_bins].sum(axis=1)


@dataclass
class Selection:
    """What a select keeps: ``objects`` (O,) bool, and ``views`` (O, V) bool, or None when no
    view filter was given (all views of a kept object are kept)."""

    objects: np.ndarray
    views: np.ndarray | None = None
    filters: dict[str, object] = field(default_factory=dict)
    grasps: np.ndarray | None = None  # (O, G) bool over the stored grasp slots, or None

    def rewritten(self) -> np.ndarray:
        """Indices of kept objects some of whose views are dropped (their shards are
        rewritten; the others' are linked)."""
        if self.views is None:
            return np.zeros(0, dtype=np.int64)
        return np.flatnonzero(self.objects & ~self.views.all(axis=1))


def selection(
    object_masks: Sequence[np.ndarray],
    view_masks: Sequence[np.ndarray],
    done: np.ndarray,
    filters: dict[str, object],
    grasp_masks: Sequence[np.ndarray] = (),
) -> Selection:
    """Combine filters (all must hold): object masks (O,), view masks (O, V) and grasp masks
    (O, G). With a view or grasp filter, views and grasps of objects that are not done are
    never kept, and objects left with no kept view or no kept grasp are dropped. Refuses
    (:class:`CurateError`) a selection that keeps nothing."""
    keep = np.ones(len(done), dtype=bool)
    for m in object_masks:
        keep &= m
    grasps = None
    if grasp_masks:
        grasps = np.asarray(done, dtype=bool)[:, None] & keep[:, None]
        for m in grasp_masks:
            grasps = grasps & np.asarray(m, dtype=bool)
        keep &= grasps.any(axis=1)
    views = None
    if view_masks:
        views = np.asarray(done, dtype=bool)[:, None] & keep[:, None]
        for m in view_masks:
            views = views & m
        keep &= views.any(axis=1)
        views &= keep[:, None]
    if grasps is not None:
        grasps &= keep[:, None]
    if not keep.any():
        given = ", ".join(f"{k}={v!r}" for k, v in filters.items()) or "none"
        raise CurateError(f"the filters keep no object (filters: {given}); nothing was written")
    return Selection(keep, views, dict(filters), grasps)


def resample_grasps(
    kept: np.ndarray, source_index: np.ndarray | None, n_grasps: int, rng: np.random.Generator
) -> np.ndarray:
    """(G,) int: the stored grasp slots an object holds after a grasp filter. ``kept`` (G,)
    bool marks the slots the filter keeps; slots that repeat a source row (``source_index``
    (G,), -1 where unrecorded: then slots are taken as distinct) count once. With all G
    distinct slots kept, the slots are returned unchanged (no rewrite); otherwise the K
    distinct kept slots, each once, in a random order, then again in a new random order, ...
    until G (every kept grasp appears once before any appears twice, as the render stage
    fills)."""
    slots = np.flatnonzero(np.asarray(kept, dtype=bool))
    if slots.size == 0:
        raise ValueError("no grasp is kept")
    if source_index is not None:
        si = np.asarray(source_index)[slots]
        recorded = si >= 0
        _, first = np.unique(si[recorded], return_index=True)
        slots = np.sort(np.concatenate([slots[recorded][first], slots[~recorded]]))
    if slots.size == n_grasps:
        return slots
    rounds = -(-n_grasps // slots.size)
    order = np.concatenate([rng.permutation(slots.size) for _ in range(rounds)])[:n_grasps]
    return slots[order]
