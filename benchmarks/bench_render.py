"""Per-view render cost of each backend against Acronym's per-view renderer, same meshes and
poses, 400 x 400, 1024 points."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from benchmarks.meshes import MESH_NAMES

HERE = Path(__file__).resolve().parent
OURS = ("raycast", "pyrender-egl", "pyrender-osmesa")
VIEWS, REFERENCE_VIEWS = 100, 20


def _run(backend: str, views: int) -> list[dict]:
    cmd = [sys.executable, str(HERE / "render_views.py"), backend, str(views), ",".join(MESH_NAMES)]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        return [{"backend": backend, "error": out.stderr.strip().splitlines()[-1:]}]
    return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]


def run() -> list[str]:
    rows = [r for b in OURS for r in _run(b, VIEWS)]
    ref = {r["mesh"]: r for r in _run("acronym-reference", REFERENCE_VIEWS) if "mesh" in r}
    lines = [
        "## Render, per view (one process)",
        "",
        f"`python benchmarks/render_views.py BACKEND {VIEWS} {','.join(MESH_NAMES)}`, one process "
        "per backend; the same mug meshes and seeded camera poses for all; 400 x 400, 30 degrees, "
        f"1024 points by FPS. Median ms per view over {VIEWS} views ({REFERENCE_VIEWS} for "
        "Acronym's renderer: a new pyrender OffscreenRenderer and scene per view, as "
        "`acronym_render_observations.py` does).",
        "",
        "| backend | mesh | faces | render | back-project | FPS | whole view "
        "| x faster than Acronym's |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['backend']} | failed: {r['error']} | | | | | | |")
            continue
        base = ref.get(r["mesh"])
        ratio = f"{base['total_ms'] / r['total_ms']:.0f}x" if base else "-"
        lines.append(
            f"| {r['backend']} | {r['mesh']} | {r['faces']} | {r['render_ms']} | "
            f"{r['backproject_ms']} | {r['fps_ms']} | {r['total_ms']} | {ratio} |"
        )
    for name, r in ref.items():
        lines.append(
            f"| Acronym reference | {name} | {r['faces']} | {r['render_ms']} | "
            f"{r['backproject_ms']} | {r['fps_ms']} | {r['total_ms']} | 1x |"
        )
    lines.append("")
    return lines
