"""Per-object bootstrap intervals, pooled over training seeds, and the verdict they give.

The unit of resampling is the **object** (views of one object are not independent, and the
held-out objects are the sample the claims generalise from). A method may have several
training seeds (runs); its per-object values are an array ``(S, O)``: seed ``s``, object
``o``. One bootstrap resample draws ``O`` objects with replacement and, for each method
independently, ``S`` of its seeds with replacement (seed-to-seed variation enters the
interval); the statistic is the mean over the drawn seeds and objects. **Paired**: both
methods of a comparison use the same drawn objects, so per-object differences (an easy object
is easy for both) cancel. Intervals are percentile intervals at 95%.

Verdicts (:func:`verdict`) on a claim ``statistic >= margin`` ("at least"): ``holds`` when the
whole interval lies at or above the margin, ``does not hold`` when it lies wholly below, else
``inconclusive``; on a strict claim ``statistic > margin`` ("above") the margin itself counts
against it (an interval ``[0, 0]`` does not make "above" hold). Nothing is called held on a
point estimate alone.
"""

from __future__ import annotations

import math

import numpy as np

N_BOOT = 2000
LEVEL = 0.95
VERDICTS = ("holds", "does not hold", "inconclusive")


def _as_values(x: np.ndarray) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2:
        raise ValueError(f"per-object values must be (objects,) or (seeds, objects), got {a.shape}")
    return a


def _resampled_means(
    a: np.ndarray, objs: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """``(B,)``: for each resample, the mean over ``a``'s drawn seeds and the drawn objects."""
    S = a.shape[0]
    seeds = rng.integers(S, size=(objs.shape[0], S))
    return a[seeds[:, :, None], objs[:, None, :]].mean(axis=(1, 2))


def _interval(est: float, boot: np.ndarray, level: float) -> dict[str, float]:
    q = (1 - level) / 2
    ok = boot[np.isfinite(boot)]
    if not ok.size or not math.isfinite(est):
        return {"estimate": est, "lo": math.nan, "hi": math.nan}
    lo, hi = np.quantile(ok, [q, 1 - q])
    return {"estimate": est, "lo": float(lo), "hi": float(hi)}


def bootstrap_mean(values: np.ndarray, rng: np.random.Generator, n_boot: int = N_BOOT,
                   level: float = LEVEL) -> dict[str, float]:  # fmt: skip
    """Mean of per-object values ``(O,)`` or ``(S, O)`` with its bootstrap interval;
    objects with a non-finite value in any seed are left out. ``objects`` is how many stayed."""
    a = _as_values(values)
    a = a[:, np.isfinite(a).all(axis=0)]
    n_obj = a.shape[1]
    if n_obj == 0:
        return {"estimate": math.nan, "lo": math.nan, "hi": math.nan, "objects": 0}
    objs = rng.integers(n_obj, size=(n_boot, n_obj))
    out = _interval(float(a.mean()), _resampled_means(a, objs, rng), level)
    return {**out, "objects": n_obj}


def paired_bootstrap(a: np.ndarray, b: np.ndarray, rng: np.random.Generator,
                     stat: str = "diff", n_boot: int = N_BOOT,
                     level: float = LEVEL) -> dict[str, float]:  # fmt: skip
    """``mean(a) - mean(b)`` (``stat="diff"``) or ``mean(a) / mean(b)`` (``"ratio"``) over the
    objects both have (columns: the same objects in the same order; rows: each method's
    seeds), with the paired bootstrap interval."""
    A, Bv = _as_values(a), _as_values(b)
    if A.shape[1] != Bv.shape[1]:
        raise ValueError(f"paired values need the same objects: {A.shape} vs {Bv.shape}")
    keep = np.isfinite(A).all(axis=0) & np.isfinite(Bv).all(axis=0)
    A, Bv = A[:, keep], Bv[:, keep]
    n_obj = A.shape[1]
    if n_obj == 0:
        return {"estimate": math.nan, "lo": math.nan, "hi": math.nan, "objects": 0}
    objs = rng.integers(n_obj, size=(n_boot, n_obj))
    ma, mb = _resampled_means(A, objs, rng), _resampled_means(Bv, objs, rng)
    if stat == "diff":
        est, boot = float(A.mean() - Bv.mean()), ma - mb
    elif stat == "ratio":
        with np.errstate(divide="ignore", invalid="ignore"):
            est = float(A.mean() / Bv.mean()) if Bv.mean() != 0 else math.nan
            boot = np.where(mb != 0, ma / np.where(mb != 0, mb, 1.0), np.nan)
    else:
        raise ValueError(f"stat must be 'diff' or 'ratio', got {stat!r}")
    return {**_interval(est, boot, level), "objects": n_obj}


def verdict(lo: float, hi: float, margin: float, strict: bool = False) -> str:
    """``holds`` / ``does not hold`` / ``inconclusive`` for the claim ``value >= margin``
    (``strict``: ``value > margin``, an "above" claim, which a tie does not satisfy) given its
    interval ``[lo, hi]`` (see the module docstring); ``inconclusive`` without one."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "inconclusive"
    if lo > margin or (lo == margin and not strict):
        return "holds"
    if hi < margin or (hi == margin and strict):
        return "does not hold"
    return "inconclusive"


__all__ = ["LEVEL", "N_BOOT", "VERDICTS", "bootstrap_mean", "paired_bootstrap", "verdict"]
