"""Farthest-point sampling of point clouds to a fixed size, padded with zeros.

Uses ``fpsample.bucket_fps_kdline_sampling`` (QuickFPS, Han et al. 2023): on ~15k points to 1024
it takes a few ms where a numpy FPS takes ~150 ms (REFERENCES.md). fpsample draws its start
point from numpy's *global* generator when none is given, so we always pass one drawn from the
caller's seeded Generator: the same seed gives the same indices (fpsample is single-threaded
and deterministic for a given start).
"""

from __future__ import annotations

import math

import fpsample
import numpy as np


def _tree_height(n_points: int) -> int:
    """KD-tree height for QuickFPS (buckets of ``2**h`` points). Measured here on depth-image
    clouds sampled to 1024: h = 4 is best below ~2.5k points, 5 up to ~60k, 6 above (~100k)."""
    h = 4 if n_points < 2500 else 5 if n_points < 60000 else 6
    return max(1, min(h, int(math.log2(max(n_points, 2)))))


def farthest_point_indices(
    points: np.ndarray, n_samples: int, rng: np.random.Generator | int | None
) -> np.ndarray:
    """Indices ``(min(n_samples, M),)`` int64 of a farthest-point subset of ``points (M, 3)``,
    unique. With ``M <= n_samples`` every point is kept, in its order. The start point is drawn
    from ``rng``."""
    points = np.asarray(points)
    if points.ndim != 2:
        raise ValueError(f"points must be (M, D), got shape {points.shape}")
    if n_samples < 0:
        raise ValueError(f"n_samples must be >= 0, got {n_samples}")
    m = points.shape[0]
    if m <= n_samples:
        return np.arange(m, dtype=np.int64)
    if n_samples == 0:
        return np.zeros(0, dtype=np.int64)
    rng = np.random.default_rng(rng)
    start = int(rng.integers(m))
    idx = fpsample.bucket_fps_kdline_sampling(
        np.ascontiguousarray(points, dtype=np.float32), n_samples, _tree_height(m), start
    ).astype(np.int64)
    # Repeated points make fpsample return repeated indices (it does, for duplicates); top the
    # set up with unused indices so the result is always n_samples distinct points.
    uniq, first = np.unique(idx, return_index=True)
    if uniq.size < n_samples:
        idx = idx[np.sort(first)]
        unused = np.setdiff1d(np.arange(m), idx, assume_unique=True)
        idx = np.concatenate([idx, unused[: n_samples - idx.size]])
    return idx


def sample_points(
    points: np.ndarray, n_samples: int, rng: np.random.Generator | int | None
) -> tuple[np.ndarray, int]:
    """``(out (n_samples, 3) float32, n_valid)``: a farthest-point subset of ``points (M, 3)``
    (same frame and units), zero-padded past ``n_valid = min(M, n_samples)``."""
    idx = farthest_point_indices(points, n_samples, rng)
    out = np.zeros((n_samples, 3), dtype=np.float32)
    out[: idx.size] = np.asarray(points)[idx]
    return out, int(idx.size)
