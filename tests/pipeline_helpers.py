"""Small Acronym-style source folders for the pipeline tests (trimesh primitives, random grasps).

Meshes are written in their own units with a scale that makes them ~5-10 cm objects, so tests see
``object/scale`` applied. Grasps are random rigid poses around the object; success is random.
Everything is deterministic in ``seed``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from acbins import se3
from acbins.sources.acronym import write_grasp_file

SHAPES = ("Box", "Ball", "Can")


def shape_mesh(category: str) -> trimesh.Trimesh:
    """A watertight primitive, in centimetres (scale 0.01 makes it metres)."""
    if category == "Box":
        m = trimesh.creation.box([6.0, 4.0, 8.0])
    elif category == "Ball":
        m = trimesh.creation.icosphere(3, 4.0)
    elif category == "Can":
        m = trimesh.creation.cylinder(3.0, 10.0, sections=48)
    elif category == "Tiny":  # ~1 um: smaller than a pixel at 0.7 m, no view sees it
        m = trimesh.creation.box([1e-4, 1e-4, 1e-4])
    else:
        raise ValueError(category)
    m.apply_translation([1.0, -0.5, 2.0])  # off-centre: the aim point must follow the box
    return m


def random_grasps(rng: np.random.Generator, n: int, centre: np.ndarray) -> np.ndarray:
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = se3.random_rotations(rng, n)
    T[:, :3, 3] = centre + rng.uniform(-0.05, 0.05, (n, 3))
    return T


def make_source(
    root: Path,
    categories: tuple[str, ...] = SHAPES,
    n_grasps: int = 60,
    seed: int = 0,
    scale: float = 0.01,
) -> Path:
    """Write ``root/grasps/<Cat>_<hash>_<scale>.h5`` and ``root/meshes/<Cat>/<hash>.obj``."""
    rng = np.random.default_rng(seed)
    for k, cat in enumerate(categories):
        mesh = shape_mesh(cat)
        h = f"{k:02d}{'c0ffee' * 5}"
        rel = f"meshes/{cat}/{h}.obj"
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        mesh.export(root / rel)
        centre = mesh.bounds.mean(axis=0) * scale
        T = random_grasps(rng, n_grasps, centre)
        success = rng.random(n_grasps) < 0.6
        write_grasp_file(root / "grasps" / f"{cat}_{h}_{scale}.h5", T, success, rel, scale)
    return root
