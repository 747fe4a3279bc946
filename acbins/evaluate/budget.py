"""Equal-budget metrics (issue 25): coverage against the number of draws and against the number
of kept samples, and the draws a method spends per in-bin (successful) grasp.

The paper's coverage and AUC compare methods at one number of *draws* (400), where GoNet keeps
~99% and GraspNet filtered to GoNet's bins ~8%: they measure, in good part, how many samples
were kept. These metrics put the methods on one axis instead. Every trial's samples are i.i.d.
draws in **draw order** (the order the method produced them), so the first ``d`` draws are a
``d``-draw run of the method and the draws up to its ``k``-th kept sample are the cheapest run
that keeps ``k``:

Samples asked several bins in blocks are put in :func:`draw_order` first (interleaved across
their bins), so a prefix is a smaller run of the method.

* ``coverage@d draws``: fraction of the trial's targets covered by a kept sample among the
  first ``d`` draws; NaN when the trial has fewer than ``d`` draws (not measured there);
* ``coverage@k kept``: the same over the draws up to the ``k``-th kept one; NaN when the trial
  kept fewer than ``k`` (it did not reach that budget: the report says how many trials did);
* ``success-coverage``: the same, counting only kept samples the judge says succeed;
* ``yield`` = kept / draws and ``success yield`` = kept successes / draws (with a judged
  subset, ``--judge-subset``: success-coverage only where every kept draw was judged, and the
  success yield from the judged samples' success rate; :func:`trial_budget`); the report shows
  their inverses, **draws per in-bin grasp** and **draws per successful in-bin grasp**, from
  the mean yield over objects (a yield is finite where its inverse may not be).

Coverage uses the paper's tolerances (:func:`acbins.model.grasp_metrics.match_pairs`). Poses are
``(n, 4, 4)`` in one frame (the view's camera frame), metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from acbins.evaluate.subset import judged_prefix
from acbins.model import grasp_metrics as M

# The budget grids of the curves; the stated budgets (the numbers in the claims) are on them.
DRAW_BUDGETS = (10, 25, 50, 100, 200, 400, 800, 1600, 3200, 4800)
KEPT_BUDGETS = (5, 10, 20, 30, 50, 100, 200, 300, 400)
STATED_DRAWS = (400,)  # the paper's draw count
STATED_KEPT = (30, 300)  # ~ GraspNet filtered's kept of 400 draws (PCA bins), ~ GoNet's
CURVES = ("coverage_draws", "success_coverage_draws", "coverage_kept", "success_coverage_kept")
SCALARS = (
    "yield", "success_yield",
    *(f"coverage_d{d}" for d in STATED_DRAWS), *(f"success_coverage_d{d}" for d in STATED_DRAWS),
    *(f"coverage_k{k}" for k in STATED_KEPT), *(f"success_coverage_k{k}" for k in STATED_KEPT),
)  # fmt: skip


def draw_order(asked: np.ndarray) -> np.ndarray:
    """The order in which a method's samples count as draws for the budget curves: its samples
    interleaved across the bins asked of them (the first of each bin, then the second of
    each, ...), stable within a bin. A method asked several bins in blocks (GoNet's PCA
    selection asks +v2's bin for the first half, -v2's for the second) would otherwise reach
    the second bin only after half its draws, so a prefix would not be a smaller run of the
    method; samples asked one bin (or none, ``asked`` all equal) keep their order."""
    asked = np.asarray(asked, dtype=np.int64)
    if len(asked) == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.argsort(asked, kind="stable")
    sorted_bins = asked[order]
    starts = np.r_[0, np.flatnonzero(np.diff(sorted_bins)) + 1]
    rank = np.empty(len(asked), dtype=np.int64)
    rank[order] = np.arange(len(asked)) - np.repeat(starts, np.diff(np.r_[starts, len(asked)]))
    return np.lexsort((np.arange(len(asked)), rank))  # by rank in its bin, then draw index


def first_cover(
    targets: np.ndarray,
    samples: np.ndarray,
    usable: np.ndarray,
    max_distance: float = M.MAX_DISTANCE,
    max_angle_deg: float | None = M.MAX_ANGLE_DEG,
) -> np.ndarray:
    """``(T,)`` int64: for each target, the draw index of the first ``usable`` sample that
    covers it (``len(samples)`` where none does). ``usable (M,)`` bool: kept (for coverage)
    or kept and successful (for success-coverage)."""
    usable = np.asarray(usable, dtype=bool)
    n_t, n_s = len(np.asarray(targets)), len(usable)
    out = np.full(n_t, n_s, dtype=np.int64)
    idx = np.flatnonzero(usable)
    if n_t == 0 or len(idx) == 0:
        return out
    ti, si = M.match_pairs(targets, np.asarray(samples)[idx], max_distance, max_angle_deg)
    np.minimum.at(out, ti, idx[si])
    return out


def coverage_at_draws(first: np.ndarray, n_draws: int, budgets: Sequence[int]) -> np.ndarray:
    """Coverage after each of ``budgets`` draws (``first``: :func:`first_cover`); NaN past the
    trial's ``n_draws`` or without targets."""
    first = np.asarray(first)
    b = np.asarray(budgets, dtype=np.int64)
    if len(first) == 0:
        return np.full(len(b), math.nan)
    cov = (first[None, :] < b[:, None]).mean(axis=1)
    return np.where(b <= n_draws, cov, math.nan)


def coverage_at_kept(first: np.ndarray, kept: np.ndarray, budgets: Sequence[int]) -> np.ndarray:
    """Coverage over the draws up to each budget's ``k``-th kept sample; NaN where fewer than
    ``k`` were kept or without targets."""
    first = np.asarray(first)
    pos = np.flatnonzero(np.asarray(kept, dtype=bool))  # draw index of the j-th kept, j = 0..
    b = np.asarray(budgets, dtype=np.int64)
    if len(first) == 0:
        return np.full(len(b), math.nan)
    reach = b <= len(pos)
    last = np.where(reach, pos[np.clip(b - 1, 0, max(len(pos) - 1, 0))] if len(pos) else 0, -1)
    cov = (first[None, :] <= last[:, None]).mean(axis=1)
    return np.where(reach, cov, math.nan)


def trial_budget(
    targets: np.ndarray,
    samples: np.ndarray,
    kept: np.ndarray,
    success: np.ndarray,
    max_distance: float = M.MAX_DISTANCE,
    max_angle_deg: float | None = M.MAX_ANGLE_DEG,
    draw_budgets: Sequence[int] = DRAW_BUDGETS,
    kept_budgets: Sequence[int] = KEPT_BUDGETS,
    judged: np.ndarray | None = None,
) -> dict[str, Any]:
    """One trial's equal-budget record: its draws, kept, judged and judged successes, the
    curves of :data:`CURVES` on the budget grids (lists, NaN where not measured) and the
    scalars of :data:`SCALARS`. ``samples (M, 4, 4)`` are every draw in draw order, ``kept``
    and ``success`` ``(M,)`` (success only read where judged).

    ``judged (M,)`` bool: the kept samples the judge decided (default: every kept one;
    :mod:`acbins.evaluate.subset`). Success-coverage counts judged successes only and is
    measured only at budgets whose draws hold no kept sample left unjudged (NaN past that:
    not measured, never an undercount); the success yield is the yield times the success
    rate of the judged samples (with every kept sample judged: kept successes / draws)."""
    kept = np.asarray(kept, dtype=bool)
    judged = kept if judged is None else kept & np.asarray(judged, dtype=bool)
    good = judged & np.asarray(success, dtype=bool)
    n = len(kept)
    f_cov = first_cover(targets, samples, kept, max_distance, max_angle_deg)
    f_suc = first_cover(targets, samples, good, max_distance, max_angle_deg)
    complete = judged_prefix(kept, judged)  # draws whose success counts are complete
    k_complete = int(kept[:complete].sum())

    def suc_draws(budgets: Sequence[int]) -> np.ndarray:
        cov = coverage_at_draws(f_suc, n, budgets)
        return np.where(np.asarray(budgets) <= complete, cov, math.nan)

    def suc_kept(budgets: Sequence[int]) -> np.ndarray:
        cov = coverage_at_kept(f_suc, kept, budgets)
        return np.where(np.asarray(budgets) <= k_complete, cov, math.nan)

    curves = {
        "coverage_draws": coverage_at_draws(f_cov, n, draw_budgets),
        "success_coverage_draws": suc_draws(draw_budgets),
        "coverage_kept": coverage_at_kept(f_cov, kept, kept_budgets),
        "success_coverage_kept": suc_kept(kept_budgets),
    }
    n_kept, n_judged, n_good = int(kept.sum()), int(judged.sum()), int(good.sum())
    if n_judged == n_kept:
        s_yield = n_good / n if n else math.nan
    else:  # the kept fraction times the judged samples' success rate
        s_yield = (n_kept / n) * (n_good / n_judged) if n and n_judged else math.nan
    out: dict[str, Any] = {
        "draws": n, "kept": n_kept, "judged": n_judged, "successes": n_good,
        "yield": float(n_kept / n) if n else math.nan,
        "success_yield": float(s_yield),
    }  # fmt: skip
    for d in STATED_DRAWS:
        out[f"coverage_d{d}"] = float(coverage_at_draws(f_cov, n, [d])[0])
        out[f"success_coverage_d{d}"] = float(suc_draws([d])[0])
    for k in STATED_KEPT:
        out[f"coverage_k{k}"] = float(coverage_at_kept(f_cov, kept, [k])[0])
        out[f"success_coverage_k{k}"] = float(suc_kept([k])[0])
    out["curves"] = {k: v.tolist() for k, v in curves.items()}
    return out


def _nan(x: Any) -> Any:
    if isinstance(x, list):
        return [math.nan if v is None else v for v in x]
    return math.nan if x is None else x


def _nanmean(a: np.ndarray, axis: int = 0) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    ok = np.isfinite(a)
    n = ok.sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, np.where(ok, a, 0.0).sum(axis=axis) / np.maximum(n, 1), np.nan)


def _per_object(by_obj: dict[str, list[dict[str, Any]]], get: Any) -> np.ndarray:
    """Each object's mean (NaN left out) of ``get(budget record)`` over its trials; None (NaN
    in a report.json) is NaN."""
    return np.array([_nanmean(np.array([_nan(get(b)) for b in recs], dtype=np.float64))
                     for recs in by_obj.values()])  # fmt: skip


# success-coverage curve -> the coverage curve of the same budgets (where a trial reached them)
_REACHED_BY = {"success_coverage_draws": "coverage_draws",
               "success_coverage_kept": "coverage_kept"}  # fmt: skip


def _unjudged(rows: Sequence[dict[str, Any]], curve: str) -> np.ndarray:
    """Per budget of ``curve`` (a success-coverage curve): does some trial reach it (its
    coverage measured) without its success-coverage measured (kept samples left unjudged by
    ``--judge-subset``)? The mean over the other trials would be over those that kept few
    samples, a harder subset, so such a budget is not measured for the method."""
    cov = np.array([_nan(t["budget"]["curves"][_REACHED_BY[curve]]) for t in rows], float)
    suc = np.array([_nan(t["budget"]["curves"][curve]) for t in rows], float)
    return (np.isfinite(cov) & ~np.isfinite(suc)).any(axis=0)


def method_curves(
    trials: Sequence[dict[str, Any]], methods: Sequence[str]
) -> dict[str, dict[str, Any]]:
    """Per method: each curve of :data:`CURVES` averaged over an object's trials, then over
    objects (budgets a trial did not reach left out), with ``objects_reached`` per budget, the
    grids, and the pooled draws per (successful) in-bin grasp (1 / the mean yield over
    objects). A success-coverage budget that some trial reached with kept samples left
    unjudged (``--judge-subset``) is not measured (NaN, 0 objects) for the method. Trials
    without a ``budget`` record (reports before issue 25) are skipped."""
    out: dict[str, dict[str, Any]] = {}
    for m in methods:
        rows = [t for t in trials if t["method"] == m and t.get("budget")]
        if not rows:
            continue
        objs = sorted({t["object"] for t in rows})
        rec: dict[str, Any] = {"draw_budgets": list(DRAW_BUDGETS),
                               "kept_budgets": list(KEPT_BUDGETS), "objects": len(objs)}
        by_obj = {o: [t["budget"] for t in rows if t["object"] == o] for o in objs}


        for c in CURVES:
            per_obj = _per_object(by_obj, lambda b, c=c: b["curves"][c])
            mean = _nanmean(per_obj)
            reached = np.isfinite(per_obj).sum(axis=0)
            if c in _REACHED_BY:  # success-coverage: only where every trial there was judged
                unjudged = _unjudged(rows, c)
                mean, reached = np.where(unjudged, np.nan, mean), np.where(unjudged, 0, reached)
            rec[c] = np.asarray(mean, dtype=np.float64).tolist()
            rec[f"{c}_objects"] = np.asarray(reached).astype(int).tolist()
        for y in ("yield", "success_yield"):
            per_obj = _per_object(by_obj, lambda b, y=y: b[y])
            mean = float(_nanmean(per_obj))
            rec[y] = mean
            rec[f"draws_per_{'success' if y == 'success_yield' else 'kept'}"] = (
                1.0 / mean if mean > 0 else math.inf
            )
        out[m] = rec
    return out


__all__ = [
    "CURVES",
    "DRAW_BUDGETS",
    "KEPT_BUDGETS",
    "SCALARS",
    "STATED_DRAWS",
    "STATED_KEPT",
    "coverage_at_draws",
    "coverage_at_kept",
    "draw_order",
    "first_cover",
    "method_curves",
    "trial_budget",
]
