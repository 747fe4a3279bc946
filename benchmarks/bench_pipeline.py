"""The whole render stage (`acbins render`: plan, render, back-project, FPS, transform, write)
on 1 and 2 local worker processes, for mugs of ~2k, ~20k and ~200k faces, at the paper's
settings (100 views, 1000 grasps, 1024 points, 400 x 400), and the projection to Acronym's size."""

from __future__ import annotations

import shutil
import statistics
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.meshes import MESH_NAMES, mug

N_OBJECTS = 12  # per mesh size: one mesh file at 12 scales, as Acronym has meshes at several
REPEATS = 3
ACRONYM_OBJECTS = 8836  # grasp files in the released Acronym tarball (REFERENCES.md)


def _source(root: Path, name: str) -> Path:
    """An Acronym-style folder: one mug mesh, N_OBJECTS grasp files at scales 0.75-1.25."""
    from acbins import se3
    from acbins.sources.acronym import write_grasp_file

    mesh = mug(name)
    (root / "meshes" / "Mug").mkdir(parents=True)
    mesh.export(root / "meshes" / "Mug" / f"{name}.obj")
    rng = np.random.default_rng(0)
    for i, scale in enumerate(np.linspace(0.75, 1.25, N_OBJECTS)):
        T = np.tile(np.eye(4), (2000, 1, 1))
        T[:, :3, :3] = se3.random_rotations(rng, 2000)
        T[:, :3, 3] = rng.uniform(-0.1, 0.1, (2000, 3))
        write_grasp_file(
            root / "grasps" / f"Mug_{name}{i}_{scale!r}.h5", T, rng.random(2000) < 0.5,
            f"meshes/Mug/{name}.obj", float(scale),
        )
    return root


def _once(source: Path, out: Path, workers: int) -> dict:
    from acbins.pipeline.render import run_render

    shutil.rmtree(out, ignore_errors=True)
    s = run_render(source, out, {"seed": 0}, workers=workers)
    assert s.done == s.objects and not s.failed, s.as_dict()
    return {"vps": s.views_per_s, "rss": max(s.peak_rss_mb.values(), default=float("nan"))}


def run() -> list[str]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name in MESH_NAMES:
            source = _source(tmp / name, name)
            faces = len(mug(name).faces)
            res = {w: [_once(source, tmp / f"{name}-{w}.zarr", w) for _ in range(REPEATS)]
                   for w in (1, 2)}
            v1 = statistics.median(r["vps"] for r in res[1])
            v2 = statistics.median(r["vps"] for r in res[2])
            rss = max(r["rss"] for w in res for r in res[w])
            rows.append((name, faces, v1, v2, rss))
    lines = [
        "## Render stage, whole pipeline",
        "",
        f"`run_render` (what `acbins render SOURCE --out STORE --workers W` runs) on {N_OBJECTS} "
        f"objects per mesh (one mug mesh at {N_OBJECTS} scales), 100 views, 1000 grasps, 1024 "
        "points, 400 x 400, raycast backend. Views per second of the compute phase (render, "
        "back-projection, FPS, transform and the Zarr write, cluster start-up excluded); median "
        f"of {REPEATS} runs each; peak RSS is the largest of any worker over all runs. Local "
        "workers run without distributed's `MALLOC_TRIM_THRESHOLD_` (`engine.UNSET_ENV`: with "
        "it every large numpy temporary is a fresh mmap; the task was ~25% slower). Aim: 200 "
        "views/s on 2 workers at 20k faces, peak RSS under 1 GB.",
        "",
        "| mesh | faces | views/s, 1 worker | views/s, 2 workers | objects/s, 1 / 2 workers | "
        "scaling 2 vs 1 | peak RSS per worker |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, faces, v1, v2, rss in rows:
        lines.append(
            f"| {name} | {faces} | {v1:.0f} | {v2:.0f} | {v1 / 100:.2f} / {v2 / 100:.2f} | "
            f"{v2 / v1 / 2:.0%} | {rss:.0f} MB |"
        )
    v20 = next(v2 for name, _, _, v2, _ in rows if name == "mug-20k")
    hours = ACRONYM_OBJECTS * 100 / v20 / 3600
    lines += [
        "",
        f"Projection to Acronym's scale ({ACRONYM_OBJECTS} objects x 100 views) at the 20k-face "
        f"rate on 2 workers: {hours:.1f} h on this machine. Scaling is the 2-worker rate over "
        "twice the 1-worker rate; other work on the machine (see the load average above) "
        "lowers it first.",
        "",
    ]
    return lines
