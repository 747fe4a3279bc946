"""Intervals that match the design of an evaluation (issue 25): every level of it, paired where
runs share a training set.

A comparison of model A with model B has per-object values ``(seeds, objects)`` for each: one
row per training run (**each run counted once**), one column per evaluated object. Runs carry
their training seed; seed ``s`` of A and seed ``s`` of B trained on the same objects
(``acbins train`` draws the validation hold-out from the seed), so where both models have the
same seeds the comparison is **paired by seed** (a lucky training set is lucky for both) as well
as by object (an easy object is easy for both). A model with one run (a non-learned baseline,
or one seed) is held fixed: it contributes no seed variation.

Four intervals, all 95%, each for one question:

* ``objects``: the runs as they are, objects resampled: "do *these trained models* differ on
  new objects?" (training-seed variation ignored);
* ``seeds``: objects as they are, per-seed statistics (paired: the per-seed differences or
  ratios), a Student-t interval over the seeds: "would *another training run* on these objects
  differ?" (a percentile bootstrap of 3 values is far too narrow; the t interval is honest
  about how little 3 seeds say). Unpaired runs with several seeds on both sides fall back to a
  percentile bootstrap of the seeds, said in ``method``;
* ``two_level``: seeds resampled (the same seeds for both models when paired), then objects
  (the same objects for both): "does the *method* differ, on new objects and new training
  runs?": the interval a paper's claim about a method needs, on a split by object;
* ``categories``: categories resampled, then objects within each drawn category, then seeds:
  "does it hold on new *categories*?": the interval of a split by category; its sample size is
  the number of categories (3 categories: 3), reported as ``n``.

Statistics: ``diff`` (mean A - mean B), ``ratio`` (mean A / mean B), ``level`` (mean A; B is
None). Means are over seeds and objects; objects with a non-finite value in any run of either
model are left out (``objects`` says how many stayed).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import stats as st

from acbins.evaluate.intervals import LEVEL, N_BOOT

LEVELS = ("objects", "seeds", "two_level", "categories")


def _rows(x: np.ndarray) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    a = a[None] if a.ndim == 1 else a
    if a.ndim != 2:
        raise ValueError(f"per-object values must be (objects,) or (seeds, objects), got {a.shape}")
    return a


def _stat(stat: str, ma: np.ndarray, mb: np.ndarray | None) -> np.ndarray:
    ma = np.asarray(ma, dtype=np.float64)
    if stat == "level":
        return ma
    mb = np.asarray(mb, dtype=np.float64)
    if stat == "diff":
        return ma - mb
    if stat == "ratio":
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(mb != 0, ma / np.where(mb != 0, mb, 1.0), np.nan)
    raise ValueError(f"stat must be 'diff', 'ratio' or 'level', got {stat!r}")


def _percentile(est: float, boot: np.ndarray, level: float) -> tuple[float, float, float]:
    ok = np.asarray(boot)[np.isfinite(boot)]
    if not ok.size or not math.isfinite(est):
        return est, math.nan, math.nan
    q = (1 - level) / 2
    lo, hi = np.quantile(ok, [q, 1 - q])
    return est, float(lo), float(hi)


def pair_seeds(
    seeds_a: Sequence[Any], seeds_b: Sequence[Any] | None
) -> tuple[list[int], list[int]] | None:
    """Row indices ``(ia, ib)`` that pair A's runs with B's by training seed (seed order of A),
    or None when the runs cannot be paired: a side has one run, a seed is unknown (None) or
    repeated, or the two sides have no seed in common. Seeds only one side has are left out
    of a paired comparison (the caller reports how many runs took part)."""
    if seeds_b is None or len(seeds_a) < 2 or len(seeds_b) < 2:
        return None
    if any(s is None for s in (*seeds_a, *seeds_b)):
        return None
    if len(set(seeds_a)) != len(seeds_a) or len(set(seeds_b)) != len(seeds_b):
        return None
    common = [s for s in seeds_a if s in set(seeds_b)]
    if len(common) < 2:
        return None
    pos_b = {s: j for j, s in enumerate(seeds_b)}
    return [list(seeds_a).index(s) for s in common], [pos_b[s] for s in common]


def _seed_draws(n_rows: int, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    return rng.integers(n_rows, size=(n_boot, n_rows))


def _weighted(a: np.ndarray, seeds: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``(B,)``: per resample, the mean over the drawn seeds (rows ``seeds (B, S)``) of the
    object-weighted mean (``w (B, O)``, counts of each object in the resample)."""
    per_obj = a[seeds].mean(axis=1)  # (B, O)
    return (per_obj * w).sum(axis=1) / w.sum(axis=1)


def _category_weights(cats: np.ndarray, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """``(B, O)`` counts: categories drawn with replacement, then, for each draw of a category,
    as many of its objects as it has, with replacement (a two-stage cluster bootstrap)."""
    names, inv = np.unique(cats, return_inverse=True)
    n_cat = len(names)
    drawn = rng.multinomial(n_cat, np.full(n_cat, 1.0 / n_cat), size=n_boot)  # (B, C)
    w = np.zeros((n_boot, len(cats)))
    for c in range(n_cat):
        members = np.flatnonzero(inv == c)
        k = len(members)
        w[:, members] = rng.multinomial(drawn[:, c] * k, np.full(k, 1.0 / k))
    return w


def _aligned(
    A: np.ndarray, Bm: np.ndarray | None, seeds_a: Sequence[Any] | None,
    seeds_b: Sequence[Any] | None,
) -> tuple[np.ndarray, np.ndarray | None, tuple[list[int], list[int]] | None, np.ndarray]:
    """The rows of A and B that take part (paired by seed where they can be) and the objects
    kept (finite in every such row of both): ``(A, B, pairing, keep (O,) bool)``."""
    if Bm is not None and Bm.shape[1] != A.shape[1]:
        raise ValueError(f"paired values need the same objects: {A.shape} vs {Bm.shape}")
    seeds_a = list(seeds_a) if seeds_a is not None else [None] * len(A)
    if Bm is not None:
        seeds_b = list(seeds_b) if seeds_b is not None else [None] * len(Bm)
    if len(seeds_a) != len(A) or (Bm is not None and len(seeds_b) != len(Bm)):
        raise ValueError("one training seed per row (run) is needed")
    pairing = pair_seeds(seeds_a, seeds_b) if Bm is not None else None
    if pairing is not None:
        A, Bm = A[pairing[0]], Bm[pairing[1]]
    keep = np.isfinite(A).all(axis=0)
    if Bm is not None:
        keep &= np.isfinite(Bm).all(axis=0)
    return A[:, keep], None if Bm is None else Bm[:, keep], pairing, keep


def compare(
    a: np.ndarray,
    b: np.ndarray | None,
    rng: np.random.Generator,
    *,
    stat: str = "diff",
    seeds_a: Sequence[Any] | None = None,
    seeds_b: Sequence[Any] | None = None,
    categories: Sequence[str] | None = None,
    n_boot: int = N_BOOT,
    level: float = LEVEL,
) -> dict[str, Any]:
    """The statistic of model A against model B (``b`` None: A's level) with its interval at
    every level of :data:`LEVELS` (see the module docstring): ``{"estimate", "objects",
    "paired", "runs_a", "runs_b", "intervals": {level: {"lo", "hi", "n", "method"}}}``.

    ``a (S_a, O)``, ``b (S_b, O)``: per-object values, one row per run, the same objects in
    the same columns; ``seeds_a``/``seeds_b``: each row's training seed (None: unknown, which
    leaves the runs unpaired); ``categories (O,)``: each object's category (the
    ``categories`` level is NaN without)."""
    A = _rows(a)
    Bm = None if b is None else _rows(b)
    A, Bm, pairing, keep = _aligned(A, Bm, seeds_a, seeds_b)
    cats = None if categories is None else np.asarray(list(categories), dtype=str)[keep]
    n_obj = A.shape[1]
    out: dict[str, Any] = {
        "estimate": math.nan, "objects": int(n_obj), "paired": pairing is not None,
        "runs_a": len(A), "runs_b": 0 if Bm is None else len(Bm),
        "intervals": {lv: {"lo": math.nan, "hi": math.nan, "n": 0, "method": ""}
                      for lv in LEVELS},
    }  # fmt: skip
    if n_obj == 0:
        return out
    est = float(_stat(stat, A.mean(), None if Bm is None else Bm.mean()))
    out["estimate"] = est
    iv = out["intervals"]

    def draws(w: np.ndarray, resample_seeds: bool) -> np.ndarray:
        B = len(w)
        if not resample_seeds:
            sa = np.broadcast_to(np.arange(len(A)), (B, len(A)))
            sb = None if Bm is None else np.broadcast_to(np.arange(len(Bm)), (B, len(Bm)))
        elif pairing is not None:  # the same seeds for both models
            sa = sb = _seed_draws(len(A), B, rng)
        else:  # each side its own (a single run: always itself)
            sa = _seed_draws(len(A), B, rng)
            sb = None if Bm is None else _seed_draws(len(Bm), B, rng)
        ma = _weighted(A, sa, w)
        mb = None if Bm is None else _weighted(Bm, sb, w)
        return _stat(stat, ma, mb)

    w_obj = rng.multinomial(n_obj, np.full(n_obj, 1.0 / n_obj), size=n_boot).astype(np.float64)
    _, lo, hi = _percentile(est, draws(w_obj, False), level)
    iv["objects"] = {"lo": lo, "hi": hi, "n": int(n_obj), "method": "percentile bootstrap"}
    _, lo, hi = _percentile(est, draws(w_obj, True), level)
    how = "paired" if pairing is not None else "unpaired"
    iv["two_level"] = {"lo": lo, "hi": hi, "n": int(n_obj),
                       "method": f"percentile bootstrap, seeds {how}, then objects"}
    iv["seeds"] = _seed_interval(A, Bm, stat, pairing is not None, rng, n_boot, level)
    if cats is not None and len(np.unique(cats)) >= 2:
        _, lo, hi = _percentile(est, draws(_category_weights(cats, n_boot, rng), True), level)
        iv["categories"] = {"lo": lo, "hi": hi, "n": len(np.unique(cats)),
                            "method": "percentile bootstrap: categories, objects, seeds"}
    return out


def by_category(
    a: np.ndarray,
    b: np.ndarray | None,
    categories: Sequence[str],
    *,
    stat: str = "diff",
    seeds_a: Sequence[Any] | None = None,
    seeds_b: Sequence[Any] | None = None,
) -> dict[str, dict[str, float]]:
    """The statistic of :func:`compare` within each category alone: ``{category: {"estimate",
    "objects"}}``, over the same runs (paired by seed where :func:`compare` pairs them) and the
    same objects (those finite in every run of both models), in sorted category order.

    A point estimate per category, no interval: with few categories (a split by category holds
    out 3 or 4) it shows whether the categories agree, which the ``categories`` interval alone,
    a bootstrap of so few units, can hide."""
    A = _rows(a)
    Bm = None if b is None else _rows(b)
    cats = np.asarray(list(categories), dtype=str)
    if len(cats) != A.shape[1]:
        raise ValueError(f"one category per object is needed: {len(cats)} for {A.shape[1]}")
    A, Bm, _, keep = _aligned(A, Bm, seeds_a, seeds_b)
    cats = cats[keep]
    out: dict[str, dict[str, float]] = {}
    for c in np.unique(cats):
        m = cats == c
        mb = None if Bm is None else Bm[:, m].mean()
        out[str(c)] = {"estimate": float(_stat(stat, A[:, m].mean(), mb)),
                       "objects": int(m.sum())}  # fmt: skip
    return out


def _seed_interval(
    A: np.ndarray, Bm: np.ndarray | None, stat: str, paired: bool,
    rng: np.random.Generator, n_boot: int, level: float,
) -> dict[str, Any]:  # fmt: skip
    """The ``seeds`` level: per-seed statistics over every object, a t interval over them."""
    ma = A.mean(axis=1)  # per run, over the objects
    mb = None if Bm is None else Bm.mean(axis=1)
    if Bm is None or paired or len(Bm) == 1 or len(A) == 1:
        if Bm is None:
            per = _stat(stat, ma, None)
        elif paired:
            per = _stat(stat, ma, mb)
        elif len(Bm) == 1:  # B fixed: A's seeds against it
            per = _stat(stat, ma, np.full_like(ma, mb[0]))
        else:  # A fixed: B's seeds against it
            per = _stat(stat, np.full_like(mb, ma[0]), mb)
        per = per[np.isfinite(per)]
        n = len(per)
        if n < 2:
            return {"lo": math.nan, "hi": math.nan, "n": int(n), "method": "t over seeds"}
        half = st.t.ppf(1 - (1 - level) / 2, n - 1) * per.std(ddof=1) / math.sqrt(n)
        m = float(per.mean())
        return {"lo": m - half, "hi": m + half, "n": int(n),
                "method": "t over seeds" + (" (paired)" if paired else "")}  # fmt: skip
    sa, sb = _seed_draws(len(A), n_boot, rng), _seed_draws(len(Bm), n_boot, rng)
    boot = _stat(stat, ma[sa].mean(axis=1), mb[sb].mean(axis=1))
    _, lo, hi = _percentile(float(_stat(stat, ma.mean(), mb.mean())), boot, level)
    return {"lo": lo, "hi": hi, "n": int(min(len(A), len(Bm))),
            "method": "percentile bootstrap of unpaired seeds"}  # fmt: skip


def matched_level(heldout: str) -> str:
    """The interval a claim about a method needs on a split held out by ``heldout``
    (``objects`` or ``categories``): ``two_level``, resp. ``categories``."""
    return "categories" if heldout == "categories" else "two_level"


__all__ = ["LEVELS", "by_category", "compare", "matched_level", "pair_seeds"]
