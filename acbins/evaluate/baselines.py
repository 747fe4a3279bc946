"""Grasp samplers that learn nothing, the bar a learned sampler must clear (issue 13).

Both answer the same question GoNet does: ``n`` grasps for a view's partial cloud, sample ``i``
asked to approach within flat bin ``asked[i]`` of a :class:`~acbins.bins.BinSpec`. Frames and
units: the view's camera frame (OpenCV), metres; poses ``(n, 4, 4)`` in the Acronym / Panda
grasp frame (+z approach, fingertip centre :data:`~acbins.conventions.FINGERTIP_OFFSET` along
+z).

* **Per-bin mean grasp** (:func:`fit_bin_means`, :func:`bin_mean_grasps`): for every flat bin,
  the constant grasp minimising the control-point loss over the *training* split's successful
  grasps in that bin, in the training frame (camera frame centred on the cloud's mean,
  :mod:`acbins.data`); at evaluation it is shifted by the view's cloud mean. It sees the bin and
  where the cloud is, nothing of its shape: a GoNet whose posterior collapsed decodes about this
  grasp (docs/learning.md). A bin without training grasps gets the mean over all bins.
* **Geometric** (:func:`geometric_grasps`): approach along the asked bin's centre direction
  (:meth:`BinSpec.centre_direction`), aimed so that the fingertip centre lies on the line through
  the cloud's centroid, a depth ``d ~ U(GEOMETRIC_DEPTH)`` past it along the approach, and a
  roll about the approach drawn uniformly from [0, 2 pi).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from acbins import se3
from acbins.bins import BinSpec
from acbins.conventions import FINGERTIP_OFFSET

GEOMETRIC_DEPTH = (-0.03, 0.03)  # m, fingertip centre past the centroid along the approach
FIT_GRASPS_PER_VIEW = 16  # training grasps drawn per view for the per-bin means


@dataclass(frozen=True)
class BinMeans:
    """The per-bin mean grasps of one resolution: ``table (n_bins, 7)`` translation +
    quaternion (w, x, y, z) in the centred camera frame; ``fitted (n_bins,)`` which bins had
    training grasps (the others hold the overall mean)."""

    spec: BinSpec
    table: np.ndarray
    fitted: np.ndarray


def fit_bin_means(store, spec: BinSpec, split: str = "train", k: int = FIT_GRASPS_PER_VIEW,
                  seed: int = 0, steps: int = 300) -> BinMeans:  # fmt: skip
    """:class:`BinMeans` of ``spec`` fitted on the successful grasps of ``split``'s views
    (``k`` drawn per view, seeded as training draws them)."""
    from acbins.data import ViewDataset
    from acbins.model.metrics import collect_grasps, fit_constant_grasps

    data = collect_grasps(ViewDataset(store, spec=spec, split=split, k=k, seed=seed))
    if len(data.g7) == 0:
        raise ValueError(f"no successful grasp in the {split!r} split to fit bin means on")
    overall = fit_constant_grasps(data.g7, steps=steps)
    per_bin = fit_constant_grasps(data.g7, data.flat, spec.n_bins, steps=steps)
    fitted = (data.flat.bincount(minlength=spec.n_bins) > 0).numpy()
    per_bin[~fitted] = overall[0]
    return BinMeans(spec, per_bin.double().numpy(), fitted)


def bin_mean_grasps(means: BinMeans, points: np.ndarray, asked: np.ndarray) -> np.ndarray:
    """Camera-frame poses ``(n, 4, 4)``: the mean grasp of each asked bin, shifted by the mean
    of the cloud ``points (N, 3)`` (undoing the training frame's centring)."""
    g7 = means.table[np.asarray(asked, dtype=np.int64)].copy()
    g7[:, :3] += np.asarray(points, dtype=np.float64).mean(axis=0)
    return se3.pose_from_7(g7)


def approach_frames(approach: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """Rotations ``(n, 3, 3)`` whose +z (third column) is the unit ``approach (n, 3)``, rolled
    by ``roll (n,)`` radians about it from a fixed reference closing axis."""
    a = np.asarray(approach, dtype=np.float64)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    helper = np.where(np.abs(a[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    x0 = np.cross(helper, a)
    x0 /= np.linalg.norm(x0, axis=-1, keepdims=True)
    y0 = np.cross(a, x0)
    r = np.asarray(roll, dtype=np.float64)[:, None]
    x = np.cos(r) * x0 + np.sin(r) * y0
    y = np.cross(a, x)
    return np.stack([x, y, a], axis=-1)


def geometric_grasps(spec: BinSpec, points: np.ndarray, asked: np.ndarray,
                     rng: np.random.Generator,
                     depth: tuple[float, float] = GEOMETRIC_DEPTH) -> np.ndarray:  # fmt: skip
    """Camera-frame poses ``(n, 4, 4)`` of the geometric baseline (module docstring)."""
    asked = np.asarray(asked, dtype=np.int64)
    n = len(asked)
    a = spec.centre_direction(asked).reshape(n, 3)
    R = approach_frames(a, rng.uniform(0.0, 2 * np.pi, n))
    centroid = np.asarray(points, dtype=np.float64).mean(axis=0)
    d = rng.uniform(depth[0], depth[1], n)[:, None]
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = centroid + d * a - FINGERTIP_OFFSET * a  # fingertip centre at centroid + d a
    return T


__all__ = [
    "FIT_GRASPS_PER_VIEW",
    "GEOMETRIC_DEPTH",
    "BinMeans",
    "approach_frames",
    "bin_mean_grasps",
    "fit_bin_means",
    "geometric_grasps",
]
