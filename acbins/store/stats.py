"""What a user checks before training, computed from a :class:`~acbins.store.Store`.

:func:`compute_stats` returns a JSON-serialisable dict. It reads only what it needs: the
``views/n_points`` and ``grasps/success`` arrays whole (4 bytes per view, 1 per grasp), the
done/failure records, and for a labelled resolution one object's labels at a time; it never
reads points or poses.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from acbins.bins import BinSpec
from acbins.store import integrity, layout, records
from acbins.store.errors import StoreError
from acbins.store.reader import Store
from acbins.store.schema import DoneRecord

# the arrays whose metadata stats checks (a deleted zarr.json hides every object's data)
CHECKED = (*layout.OBJECT_ARRAYS, "objects/scale", *layout.expected_shapes(1, 1, 1))

POINTS_HISTOGRAM_BINS = 20


def _summary(x: np.ndarray) -> dict[str, float | int | None]:
    """min / median / mean / max of ``x`` as plain numbers (None when empty)."""
    if x.size == 0:
        return {"min": None, "median": None, "mean": None, "max": None}
    kind = int if np.issubdtype(x.dtype, np.integer) else float
    return {
        "min": kind(x.min()),
        "median": float(np.median(x)),
        "mean": float(x.mean()),
        "max": kind(x.max()),
    }


def _objects_section(store: Store, done: np.ndarray) -> dict[str, Any]:
    fails = {i: r for i, r in store.failures.items() if not done[i]}
    failed = np.zeros_like(done)
    failed[list(fails)] = True
    split = store.objects.split
    by_split = {
        s: {
            "total": int((split == s).sum()),
            "done": int((done & (split == s)).sum()),
        }
        for s in layout.SPLITS
    }
    return {
        "total": store.n_objects,
        "done": int(done.sum()),
        "failed": int(failed.sum()),
        "pending": int((~done & ~failed).sum()),
        "splits": by_split,
        "failures": [
            {
                "index": i,
                "id": r.id,
                "stage": r.stage,
                "error_type": r.error_type,
                "message": r.message,
            }
            for i, r in sorted(fails.items())
        ],
    }


def _views_section(n_points: np.ndarray, n_max: int) -> dict[str, Any]:
    counts, edges = np.histogram(n_points, bins=POINTS_HISTOGRAM_BINS, range=(0, n_max))
    empty = int((n_points == 0).sum())
    return {
        "total": int(n_points.size),
        "empty": empty,
        "empty_fraction": empty / n_points.size if n_points.size else None,
        "points": _summary(n_points),
        "points_nonempty": _summary(n_points[n_points > 0]),
        "points_histogram": {"edges": edges.tolist(), "counts": counts.tolist()},
        # views whose cloud was capped at the asked size (the histogram's last bar holds them)
        "full": int((n_points >= n_max).sum()) if n_max > 0 else 0,
        "points_max": int(n_max),
    }


def _grasps_section(success: np.ndarray) -> dict[str, Any]:
    per_object = success.mean(axis=1) if success.size else np.zeros(0)
    return {
        "total": int(success.size),
        "successful": int(success.sum()),
        "success_fraction": float(success.mean()) if success.size else None,
        "per_object_success_fraction": _summary(per_object),
    }


def _bins_section(
    store: Store, spec: BinSpec, done: np.ndarray, success: np.ndarray, n_points: np.ndarray
) -> dict[str, Any]:
    """Successful grasps per bin (summed over views), and per view the number of bins that
    hold at least one successful grasp (views with points only: the ones a model sees).
    ``success`` and ``n_points`` are the whole (O, G) and (O, V) arrays."""
    name = spec.name
    base: dict[str, Any] = {"spec": name, "ny": spec.ny, "np": spec.np}
    if name not in store.label_specs():
        return {**base, "labelled": False, "available": store.label_specs()}
    labelled = store.labels_done(name) & done
    per_bin = np.zeros(spec.n_bins, dtype=np.int64)
    bins_per_view: list[np.ndarray] = []
    V = store.n_views
    for i in np.flatnonzero(labelled):
        lab = store.labels(name, int(i)).astype(np.int64)  # (V, G, 2)
        ok = (lab[..., 0] < spec.np) & (lab[..., 1] < spec.ny)  # unwritten (255) is no bin
        flat = np.where(ok, lab[..., 0] * spec.ny + lab[..., 1], spec.n_bins)
        flat = flat[:, success[i]]  # (V, S): only the successful grasps
        per_bin += np.bincount(flat.ravel(), minlength=spec.n_bins + 1)[: spec.n_bins]
        occupied = np.zeros((V, spec.n_bins + 1), dtype=bool)
        occupied[np.arange(V)[:, None], flat] = True
        seen = occupied[:, : spec.n_bins].sum(axis=1)
        bins_per_view.append(seen[n_points[i] > 0])
    per_view = np.concatenate(bins_per_view) if bins_per_view else np.zeros(0, np.int64)
    table = per_bin.reshape(spec.np, spec.ny)
    empty = np.argwhere(table == 0)
    return {
        **base,
        "labelled": True,
        "objects": int(labelled.sum()),
        "successful_per_bin": table.tolist(),
        "empty_bins": empty.tolist(),
        "n_empty_bins": len(empty),
        "bins_per_view": {
            **_summary(per_view),
            "views": int(per_view.size),
            "histogram": np.bincount(per_view, minlength=spec.n_bins + 1).tolist(),
        },
    }


def broken_objects(store: Store, done: np.ndarray, *, deep: bool = True) -> dict[int, str]:
    """Done objects whose data are not what their done-record says, by index -> the problem:
    an array's metadata missing, a listed shard file missing or of another size, and with
    ``deep`` (the default) a shard whose bytes' crc32c is not the record's
    (:mod:`acbins.store.integrity`: one read of each file, no decoding; a shard ``stats`` does
    not decode, ``views/points`` say, would otherwise pass unseen)."""
    missing = integrity.missing_arrays(store.path, CHECKED)
    idx = [int(i) for i in np.flatnonzero(done)]
    if missing:
        why = f"array metadata missing ({', '.join(m + '/zarr.json' for m in missing)})"
        return dict.fromkeys(idx, why)
    out = {}
    for i in idx:
        rec = records.get(store.path, layout.record_key(layout.DONE, i), DoneRecord)
        problem = None if rec is None else integrity.check_files(store.path, rec, deep=deep)
        if problem is not None:
            out[i] = problem
    return out


def _read_whole(
    store: Store, name: str, shape: tuple[int, int], fill: Any, broken: dict[int, str]
) -> np.ndarray:
    """Array ``name`` reshaped to (O, ...); when a chunk cannot be read, object by object, the
    unreadable ones (added to ``broken``) left at ``fill``."""
    try:
        return store._array(name)[:].reshape(shape)
    except Exception:
        pass
    out = np.full(shape, fill)
    if name in integrity.missing_arrays(store.path, [name]):
        return out
    for i in range(shape[0]):
        if i in broken:
            continue
        try:
            out[i] = store._object_block(name, i)
        except StoreError as e:
            broken[i] = e.reason
    return out


def compute_stats(
    store: Store, spec: BinSpec | None = None, *, deep: bool = True
) -> dict[str, Any]:
    """The store's statistics as a JSON-serialisable dict.

    Sections: ``objects`` (done, failed with reasons, pending, train/test), ``views`` (of done
    objects: with no points, points per view), ``grasps`` (of done objects: count and success
    fraction), ``label_specs``, and with ``spec`` (a resolution) ``bins``: successful grasps
    per ``[c_pitch][c_yaw]`` bin summed over views, the empty bins, and per view with points how
    many bins hold successful grasps; ``lineage``: the steps that made a derived store.
    ``bins.labelled`` is False when the store lacks ``spec``.
    """
    bins = spec
    done = store.done
    O, V, G = store.n_objects, store.n_views, store.n_grasps  # noqa: E741 - DESIGN.md's names
    broken = broken_objects(store, done, deep=deep)
    n_points = _read_whole(store, "views/n_points", (O, V), 0, broken)
    success = _read_whole(store, "grasps/success", (O, G), False, broken)
    bad = np.zeros(O, dtype=bool)
    bad[list(broken)] = True
    readable = done & ~bad  # a broken object's numbers are not counted; it is listed instead
    out: dict[str, Any] = {
        "store": str(store.path),
        "format_version": store.attrs.format_version,
        "counts": store.attrs.counts.model_dump(),
        "objects": _objects_section(store, done),
        "views": _views_section(n_points[readable].ravel(), store.n_points),
        "grasps": _grasps_section(success[readable]),
        "label_specs": store.label_specs(),
        "broken": [
            {"index": i, "id": str(store.objects.id[i]), "problem": why}
            for i, why in sorted(broken.items())
        ],
        # format 1.3: the steps that made a derived store (select, split, merge); [] if none
        "lineage": [st.model_dump(mode="json") for st in store.attrs.lineage or []],
    }
    if bins is not None:
        out["bins"] = _bins_section(store, bins, readable, success, n_points)
    return out
