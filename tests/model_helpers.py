"""Shared pieces of the model tests: a tiny PointNet++ (seconds on a CPU) and random poses."""

from __future__ import annotations

import numpy as np

from acbins import se3
from acbins.model.pointnet2 import PointNet2Config

TINY = PointNet2Config(
    sa1=(16, 0.05, 8, (8, 8, 16)), sa2=(8, 0.1, 8, (16, 16, 16)), global_mlp=(16, 32), fc=(32, 32)
)


def random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    """``(n, 4, 4)`` rigid poses: uniform rotations, translations ~ N(0, 5 cm)."""
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = se3.random_rotations(rng, n)
    T[:, :3, 3] = rng.normal(scale=0.05, size=(n, 3))
    return T
