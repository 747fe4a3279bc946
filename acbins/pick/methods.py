"""The methods of the picking experiments (the paper's Table III names) and the bins each asks.

Table: ``GN`` (GraspNet, every sample), ``GN-tp`` (GraspNet's samples filtered to the top-down
and PCA bins), ``GoNet-t`` (GoNet asked the top-down bin), ``GoNet-tp`` (GoNet asked the
top-down and PCA bins: a third of the samples top-down, the rest split over the bins of +v2 and
-v2, :func:`acbins.evaluate.methods.method_bins`). Shelf: ``GN``, ``GN-cf`` (GraspNet filtered
to the collision-free bins, :mod:`acbins.pick.freebins`) and ``GoNet-cf`` (GoNet asked those
bins, the samples spread evenly over them). The samplers that learn nothing
(:mod:`acbins.evaluate.baselines`) are asked the same bins as GoNet's constrained method:
``bin-mean-tp`` / ``geometric-tp`` on the table, ``bin-mean-cf`` / ``geometric-cf`` in the
shelf. Bins are of the camera frame (the models' frame).
"""

from __future__ import annotations

import numpy as np

from acbins.bins import BinSpec
from acbins.evaluate.methods import method_bins

TABLE = ("GN", "GN-tp", "GoNet-t", "GoNet-tp")
SHELF = ("GN", "GN-cf", "GoNet-cf")
BASELINES = {"table": ("bin-mean-tp", "geometric-tp"), "shelf": ("bin-mean-cf", "geometric-cf")}
# the paper's Table III averages (success %) and ratios of grasps kept (%), for the reports
PAPER_SUCCESS = {
    "table": {"GN": 58.0, "GN-tp": 66.0, "GoNet-t": 72.0, "GoNet-tp": 84.0},
    "shelf": {"GN": 14.0, "GN-cf": 30.0, "GoNet-cf": 42.0},
}
PAPER_KEPT = {
    "table": {"GN-tp": 8.63, "GoNet-t": 99.80, "GoNet-tp": 100.0},
    "shelf": {"GN-cf": 13.28, "GoNet-cf": 99.59},
}


def scene_methods(kind: str, baselines: bool = True) -> tuple[str, ...]:
    """The methods of a ``kind`` scene, in table order."""
    base = TABLE if kind == "table" else SHELF
    return base + (BASELINES[kind] if baselines else ())


def constrained_bins(kind: str, method: str, spec: BinSpec, points: np.ndarray, n: int,
                     gravity: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Flat bins ``(n,)`` asked of ``n`` samples by a constrained method (GoNet or a
    baseline): top-down (``-t``), top-down and PCA (``-tp``) or the collision-free bins
    (``-cf``, ``free``: empty gives an empty array). ``gravity`` in the camera frame."""
    if method.endswith("-cf"):
        free = np.asarray(free, np.int64)
        if len(free) == 0:
            return np.zeros(0, np.int64)
        return free[np.arange(n) % len(free)]
    if method.endswith("-tp"):
        return method_bins(spec, points, "topdown+pca", n, gravity, np.random.default_rng(0))
    if method.endswith("-t"):
        return method_bins(spec, points, "topdown", n, gravity, np.random.default_rng(0))
    raise ValueError(f"{method!r} asks no bins")


def filter_bins(kind: str, spec: BinSpec, points: np.ndarray, gravity: np.ndarray,
                free: np.ndarray) -> np.ndarray:
    """The bins GraspNet's samples are filtered to: those GoNet's constrained method of the
    scene asks (``GN-tp``: top-down and PCA; ``GN-cf``: the collision-free bins)."""
    if kind == "shelf":
        return np.unique(np.asarray(free, np.int64))
    return np.unique(constrained_bins(kind, "GoNet-tp", spec, points, 3, gravity, free))


__all__ = ["BASELINES", "PAPER_KEPT", "PAPER_SUCCESS", "SHELF", "TABLE", "constrained_bins",
           "filter_bins", "scene_methods"]
