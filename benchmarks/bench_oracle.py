"""Oracle throughput: grasps labelled per second on one core, ~10k-face mesh."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from benchmarks.common import repeat

SAMPLE = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "acronym"


def _mesh_and_poses() -> tuple[object, np.ndarray, str]:
    """The real Acronym mug subdivided to ~9.3k faces with its 2000 grasps x 5, when the sample
    is there; otherwise a built-in mug with antipodal candidates."""
    from acbins.sources.acronym import load_mesh, read_grasp_file

    files = sorted((SAMPLE / "grasps").glob("*.h5"))
    if files:
        src = read_grasp_file(files[0])
        mesh = load_mesh(src).subdivide()
        return mesh, np.concatenate([src.transforms] * 5), "Acronym mug (subdivided)"
    from acbins.synth.build import synth_object
    from acbins.synth.shapes import builtin_object

    obj = builtin_object(0, 0)
    mesh = obj.mesh.subdivide()
    poses, _ = synth_object(mesh, np.random.default_rng(0), n_grasps=10000)
    return mesh, poses, f"built-in {obj.category} (subdivided)"


def run() -> list[str]:
    from acbins.grasps.oracle import GraspOracle

    mesh, poses, name = _mesh_and_poses()
    oracle = GraspOracle(mesh)
    t = repeat(lambda: oracle.evaluate(poses), repeats=5, warmup=1)
    rate = len(poses) / t.median
    return [
        "## Oracle",
        "",
        f"`GraspOracle.evaluate` on {len(poses)} grasps, {name}, {len(mesh.faces)} faces, one "
        f"process (OPENBLAS_NUM_THREADS=1); median of 5 after a warm-up (spread {t.spread}).",
        "",
        "| grasps | faces | median s | grasps/s | target |",
        "|---:|---:|---:|---:|---:|",
        f"| {len(poses)} | {len(mesh.faces)} | {t.median:.3f} | {rate:,.0f} | 5,000 |",
        "",
    ]
