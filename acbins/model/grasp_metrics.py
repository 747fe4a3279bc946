"""The GoNet paper's grasp-sampling metrics, as pure numpy functions.

Frames and units: every pose is a ``(..., 4, 4)`` grasp pose (Acronym / Panda grasp frame, see
:mod:`acbins.conventions`) and all poses given to one call must be in **one** frame; the runner
uses the view's camera frame (OpenCV), where the bins are defined. Translations are the pose's
translation (the gripper base origin), in metres; angles are between approach directions (the
grasp's +z), in degrees where the name says ``_deg``.

* **Ratio kept** (:func:`ratio_kept`): fraction of samples whose approach lies in the asked
  bin(s). A trial that keeps nothing is a failed trial (its success is 0, :func:`success_rate`).
* **Coverage** (:func:`coverage`): of the target grasps (the view's successful ground-truth
  grasps in the 16 x 8 ground-truth bins that overlap the asked bin(s),
  :func:`coverage_targets`), the fraction with a kept sample within ``2 cm`` translation *and*
  ``10 degrees`` approach direction (GoNet). With ``max_angle_deg=None`` it is 6-DOF GraspNet's
  translation-only coverage (Mousavian et al. 2019, REFERENCES.md).
* **Success-over-coverage** (:func:`success_coverage_curve`, :func:`curve_auc`): the evaluator's
  score threshold is swept; at each threshold ``t`` the samples scoring ``>= t`` give the
  precision (successes / samples) and the coverage; the area under precision against coverage
  is taken by the trapezoid rule, over the coverage range the curve spans (no point is added
  at coverage 0), as in 6-DOF GraspNet's evaluation.
* **Top-k success** (:func:`topk_success`): the success rate of the ``k`` best-scored samples
  (the paper: 400 sampled, 20 kept).

Pairs of (target, sample) within the translation radius come from ``scipy.spatial.cKDTree``;
the angle test then runs on those pairs only, so nothing loops over samples x targets.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from acbins.bins import GROUND_TRUTH, BinSpec
from acbins.conventions import APPROACH_AXIS

MAX_DISTANCE = 0.02  # m, GoNet's and 6-DOF GraspNet's coverage radius
MAX_ANGLE_DEG = 10.0  # GoNet's approach-direction tolerance for coverage
TOP_K = 20  # the paper's top-k protocol: keep the 20 best of 400 samples
TOP_K_SAMPLES = 400
# Tolerance on the angle test so that a sample exactly on the 10-degree cone (or exactly on
# the target) is not lost to the rounding of arccos.
_ANGLE_EPS = 1e-9


def _poses(T: np.ndarray, what: str) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"{what} must have shape (n, 4, 4), got {T.shape}")
    return T


def _unit(a: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    return a / np.where(n > 0, n, 1.0)


def in_asked_bins(flat: np.ndarray, asked: np.ndarray) -> np.ndarray:
    """Boolean ``(M,)``: sample ``i``'s flat bin ``flat[i]`` is in the asked bin(s).

    ``asked`` ``(M,)`` is the bin asked of each sample (GoNet: its condition); ``asked`` of any
    other length is a set of bins any sample may fall in (GraspNet filtered to GoNet's bins).
    Flat indices are those of one :class:`~acbins.bins.BinSpec`."""
    flat = np.asarray(flat, dtype=np.int64)
    asked = np.asarray(asked, dtype=np.int64)
    if asked.shape == flat.shape:
        return flat == asked
    return np.isin(flat, asked.ravel())


def ratio_kept(kept: np.ndarray) -> float:
    """Fraction of samples kept (``kept`` bool ``(M,)``); 0.0 for no samples."""
    kept = np.asarray(kept, dtype=bool)
    return float(kept.mean()) if kept.size else 0.0


def success_rate(success: np.ndarray, kept: np.ndarray | None = None) -> float:
    """Oracle success rate of the kept samples (``success`` bool ``(M,)``, ``kept`` bool
    ``(M,)``, default all). A trial that keeps nothing is a failed trial: 0.0."""
    success = np.asarray(success, dtype=bool)
    kept = np.ones_like(success) if kept is None else np.asarray(kept, dtype=bool)
    n = int(kept.sum())
    return float(success[kept].sum() / n) if n else 0.0


def coverage_targets(
    target_poses: np.ndarray,
    asked: np.ndarray | None,
    spec: BinSpec | None,
    ground_truth: BinSpec = GROUND_TRUTH,
) -> np.ndarray:
    """Boolean ``(T,)``: which of the view's successful ground-truth grasps (camera frame,
    ``(T, 4, 4)``) are coverage targets of a trial that asked flat bin(s) ``asked`` of
    ``spec``: those whose ground-truth bin (16 x 8 by default) overlaps an asked bin.
    ``asked=None`` (unconstrained GraspNet): every grasp is a target."""
    T = _poses(target_poses, "target poses")
    if asked is None or spec is None:
        return np.ones(len(T), dtype=bool)
    if len(T) == 0:
        return np.zeros(0, dtype=bool)
    gt_bins = spec.overlap_matrix(ground_truth)[np.unique(np.asarray(asked, dtype=np.int64))]
    allowed = gt_bins.any(axis=0)  # (ground_truth.n_bins,)
    return allowed[ground_truth.flat(ground_truth.label_poses(T))]


def match_pairs(
    target_poses: np.ndarray,
    sample_poses: np.ndarray,
    max_distance: float = MAX_DISTANCE,
    max_angle_deg: float | None = MAX_ANGLE_DEG,
) -> tuple[np.ndarray, np.ndarray]:
    """(target index, sample index) int64 arrays of every pair whose translations are within
    ``max_distance`` m and, unless ``max_angle_deg`` is None, whose approach directions are
    within ``max_angle_deg`` degrees (both bounds inclusive). Poses ``(T, 4, 4)`` and
    ``(M, 4, 4)`` in one frame."""
    Tg = _poses(target_poses, "target poses")
    Sm = _poses(sample_poses, "sample poses")
    if len(Tg) == 0 or len(Sm) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    pairs = cKDTree(Tg[:, :3, 3]).sparse_distance_matrix(
        cKDTree(Sm[:, :3, 3]), max_distance, output_type="ndarray"
    )
    ti = pairs["i"].astype(np.int64)
    si = pairs["j"].astype(np.int64)
    if max_angle_deg is not None and len(ti):
        a = _unit(Tg[ti, :3, APPROACH_AXIS])
        b = _unit(Sm[si, :3, APPROACH_AXIS])
        angle = np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0))
        ok = angle <= math.radians(max_angle_deg) + _ANGLE_EPS
        ti, si = ti[ok], si[ok]
    order = np.lexsort((si, ti))  # a stable, readable order (the tree's is arbitrary)
    return ti[order], si[order]


def covered(
    target_poses: np.ndarray,
    sample_poses: np.ndarray,
    max_distance: float = MAX_DISTANCE,
    max_angle_deg: float | None = MAX_ANGLE_DEG,
) -> np.ndarray:
    """Boolean ``(T,)``: which targets have a sample within the tolerances (see
    :func:`match_pairs`)."""
    ti, _ = match_pairs(target_poses, sample_poses, max_distance, max_angle_deg)
    out = np.zeros(len(np.asarray(target_poses)), dtype=bool)
    out[ti] = True
    return out


def coverage(
    target_poses: np.ndarray,
    sample_poses: np.ndarray,
    max_distance: float = MAX_DISTANCE,
    max_angle_deg: float | None = MAX_ANGLE_DEG,
) -> float:
    """Fraction of targets ``(T, 4, 4)`` covered by the (kept) samples ``(M, 4, 4)``, same
    frame; ``max_angle_deg=None`` is 6-DOF GraspNet's translation-only variant. NaN when there
    is no target (the trial says nothing about coverage)."""
    c = covered(target_poses, sample_poses, max_distance, max_angle_deg)
    return float(c.mean()) if c.size else math.nan


def best_cover_score(
    target_poses: np.ndarray,
    sample_poses: np.ndarray,
    scores: np.ndarray,
    max_distance: float = MAX_DISTANCE,
    max_angle_deg: float | None = MAX_ANGLE_DEG,
) -> np.ndarray:
    """``(T,)`` float: for each target, the highest score among the samples that cover it
    (``-inf`` where none does). A target is covered at threshold ``t`` iff this is ``>= t``."""
    scores = np.asarray(scores, dtype=np.float64)
    ti, si = match_pairs(target_poses, sample_poses, max_distance, max_angle_deg)
    best = np.full(len(np.asarray(target_poses)), -np.inf)
    np.maximum.at(best, ti, scores[si])
    return best


def success_coverage_curve(
    scores: np.ndarray,
    success: np.ndarray,
    target_best: np.ndarray,
    thresholds: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Success (precision) and coverage as the score threshold is swept.

    ``scores`` and ``success`` ``(M,)`` are the kept samples' evaluator scores and oracle
    verdicts; ``target_best`` ``(T,)`` is :func:`best_cover_score` of the targets. At
    threshold ``t`` the samples with score ``>= t`` are used: precision = their successes /
    their number, coverage = fraction of targets with ``target_best >= t``. ``thresholds``
    defaults to the distinct sample scores, highest first (one point per tie group, so ties
    never split). Returns ``threshold``, ``precision`` (NaN where no sample passes),
    ``coverage`` (NaN without targets) and ``n`` (samples passing), each ``(K,)``.
    """
    scores = np.asarray(scores, dtype=np.float64)
    success = np.asarray(success, dtype=bool)
    target_best = np.asarray(target_best, dtype=np.float64)
    if scores.shape != success.shape:
        raise ValueError(f"scores {scores.shape} and success {success.shape} differ")
    if thresholds is None:
        thresholds = np.unique(scores)[::-1]
    t = np.asarray(thresholds, dtype=np.float64)
    # samples with score >= t: count from the ascending sort
    order = np.sort(scores)
    n = len(scores) - np.searchsorted(order, t, side="left")
    succ_sorted = success[np.argsort(scores, kind="stable")]
    # successes among the top n: total minus those below the cut
    csum = np.concatenate([[0], np.cumsum(succ_sorted)])
    wins = csum[-1] - csum[len(scores) - n]
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = np.where(n > 0, wins / np.maximum(n, 1), np.nan)
    if len(target_best):
        tb = np.sort(target_best)
        cov = (len(tb) - np.searchsorted(tb, t, side="left")) / len(tb)
    else:
        cov = np.full(len(t), np.nan)
    return {"threshold": t, "precision": precision, "coverage": cov, "n": n}


def curve_auc(coverage_: np.ndarray, precision: np.ndarray) -> float:
    """Area under precision against coverage (trapezoid rule), over the points where both are
    defined, ordered by coverage (ties keep their given order, which adds no area). NaN with
    fewer than one defined point; a single point has area 0."""
    c = np.asarray(coverage_, dtype=np.float64)
    p = np.asarray(precision, dtype=np.float64)
    ok = np.isfinite(c) & np.isfinite(p)
    if not ok.any():
        return math.nan
    c, p = c[ok], p[ok]
    order = np.argsort(c, kind="stable")
    return float(np.trapezoid(p[order], c[order]))


def topk_indices(scores: np.ndarray, k: int = TOP_K, kept: np.ndarray | None = None) -> np.ndarray:
    """Indices (int64) of the ``k`` highest-scored (kept) samples, best first; fewer if fewer
    are kept. Ties are broken by sample order."""
    scores = np.asarray(scores, dtype=np.float64)
    idx = np.arange(len(scores)) if kept is None else np.flatnonzero(np.asarray(kept, bool))
    return idx[np.argsort(-scores[idx], kind="stable")[:k]]


def topk_success(
    scores: np.ndarray,
    success: np.ndarray,
    k: int = TOP_K,
    kept: np.ndarray | None = None,
) -> float:
    """Oracle success rate of the ``k`` highest-scored (kept) samples; fewer if fewer are
    kept, 0.0 (a failed trial) if none is. Ties are broken by sample order."""
    success = np.asarray(success, dtype=bool)
    best = topk_indices(scores, k, kept)
    return float(success[best].mean()) if len(best) else 0.0


def per_bin_counts(
    sample_poses: np.ndarray, success: np.ndarray, spec: BinSpec = GROUND_TRUTH
) -> tuple[np.ndarray, np.ndarray]:
    """Samples and successes per bin of ``spec`` where each sample's approach (camera frame)
    lands: two int64 arrays ``(spec.np, spec.ny)`` (rows pitch bins, columns yaw bins)."""
    P = _poses(sample_poses, "sample poses")
    success = np.asarray(success, dtype=bool)
    if len(P) == 0:
        z = np.zeros((spec.np, spec.ny), dtype=np.int64)
        return z, z.copy()
    flat = spec.flat(spec.label_poses(P))
    n = np.bincount(flat, minlength=spec.n_bins).reshape(spec.np, spec.ny)
    s = np.bincount(flat, weights=success, minlength=spec.n_bins)
    return n.astype(np.int64), np.rint(s).astype(np.int64).reshape(spec.np, spec.ny)


__all__ = [
    "MAX_ANGLE_DEG",
    "MAX_DISTANCE",
    "TOP_K",
    "TOP_K_SAMPLES",
    "best_cover_score",
    "coverage",
    "coverage_targets",
    "covered",
    "curve_auc",
    "in_asked_bins",
    "match_pairs",
    "per_bin_counts",
    "ratio_kept",
    "success_coverage_curve",
    "success_rate",
    "topk_indices",
    "topk_success",
]
