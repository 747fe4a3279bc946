"""The collision-free bins of a scene (the paper's "-cf" methods), found from its geometry.

For every bin of a resolution, test grasps approach along the bin's centre direction (camera
frame, mapped to the world by the camera's pose) aimed at the observed cloud's centroid: the
fingertip centre at the centroid moved ``depths`` along the approach, rolled through ``rolls``
angles about it. A bin is **free** when at least ``min_free`` of its test grasps pass the
environment-collision filter (:mod:`acbins.pick.envcollide`: the open hand and its approach
from the stand-off, against the support). Nothing here looks at the object's mesh: only the
cloud a real system sees and the support geometry it knows.
"""

from __future__ import annotations

import numpy as np

from acbins.bins import BinSpec
from acbins.conventions import FINGERTIP_OFFSET
from acbins.evaluate.baselines import approach_frames
from acbins.pick.envcollide import STANDOFF, env_collisions
from acbins.pick.scene import PickScene, box_arrays

DEPTHS = (-0.02, 0.0, 0.02)  # m, fingertip centre past the centroid along the approach
ROLLS = 8  # roll angles about the approach, evenly over a half turn (the hand is symmetric)
# fraction of a bin's test grasps that must be free: 3 of 24, so that one lucky roll does not
# open a bin, while a bin whose direction fits the cell with only some rolls (the palm is
# 0.204 m wide, 0.063 m deep) is open: a 10 cm block in the default shelf has 0.17-0.21 of its
# front bins' test grasps free and none of the others'
MIN_FREE = 0.1


def bin_test_grasps(spec: BinSpec, centroid_world: np.ndarray, camera_pose: np.ndarray,
                    depths=DEPTHS, rolls: int = ROLLS) -> np.ndarray:
    """World-frame test grasps ``(n_bins, len(depths) * rolls, 4, 4)`` of every bin."""
    flat = np.arange(spec.n_bins)
    a_world = spec.centre_direction(flat) @ np.asarray(camera_pose)[:3, :3].T  # (B, 3)
    n_per = len(depths) * rolls
    a = np.repeat(a_world, n_per, axis=0)
    roll = np.tile(np.repeat(np.arange(rolls) * np.pi / rolls, len(depths)), spec.n_bins)
    d = np.tile(np.asarray(depths, float), spec.n_bins * rolls)[:, None]
    T = np.tile(np.eye(4), (len(a), 1, 1))
    T[:, :3, :3] = approach_frames(a, roll)
    T[:, :3, 3] = np.asarray(centroid_world, float) + d * a - FINGERTIP_OFFSET * a
    return T.reshape(spec.n_bins, n_per, 4, 4)


def free_fraction(spec: BinSpec, scene: PickScene, points_cam: np.ndarray,
                  standoff: float = STANDOFF) -> np.ndarray:
    """``(n_bins,)``: the fraction of each bin's test grasps that the environment leaves free,
    for the camera-frame cloud ``points_cam (N, 3)``."""
    cam = np.asarray(scene.camera_pose, float)
    centroid = cam[:3, :3] @ np.asarray(points_cam, float).mean(axis=0) + cam[:3, 3]
    T = bin_test_grasps(spec, centroid, cam)
    c, h = box_arrays(scene.boxes)
    hit = env_collisions(T.reshape(-1, 4, 4), c, h, standoff=standoff)
    return 1.0 - hit.reshape(spec.n_bins, -1).mean(axis=1)


def free_bins(spec: BinSpec, scene: PickScene, points_cam: np.ndarray,
              min_free: float = MIN_FREE, standoff: float = STANDOFF) -> np.ndarray:
    """The collision-free flat bins (int64, sorted) of ``scene`` for the cloud."""
    return np.flatnonzero(free_fraction(spec, scene, points_cam, standoff) >= min_free).astype(
        np.int64)


__all__ = ["DEPTHS", "MIN_FREE", "ROLLS", "bin_test_grasps", "free_bins", "free_fraction"]
