"""The geometric oracle against the physics judge on built-in objects (no FleX labels exist for
them): where the two judges differ. One object per built-in category, its grasps as `acbins
synth` makes them (antipodal and random candidates, collision-free), labelled by both."""

from __future__ import annotations

import tempfile
import time

import numpy as np

GRASPS = 200
SEED = 0


def run() -> list[str]:
    from acbins.grasps.agreement import confusion
    from acbins.grasps.oracle import GraspOracle
    from acbins.sim.judge import judge_grasps
    from acbins.sources.acronym import load_mesh, read_grasp_file
    from acbins.sources.folder import list_grasp_files
    from acbins.synth.build import synth_folder
    from acbins.synth.shapes import CATEGORIES

    lines = [
        "## Oracle vs physics judge on built-in objects",
        "",
        f"`acbins synth OUT --objects {len(CATEGORIES)} --seed {SEED} --grasps {GRASPS}` (one "
        "object per category), each grasp labelled by the oracle (`acbins.grasps.oracle`) and "
        "by the physics judge (`acbins.sim.judge_grasps`). Agreement is the oracle taken as "
        "reference; \"oracle only\" are grasps the oracle accepts and the shake test drops, "
        "\"physics only\" the reverse. CoACD seconds: the decomposition's cost (computed once "
        "per mesh, then cached).",
        "",
        "| object | pieces | CoACD s | oracle success | physics success | oracle only | "
        "physics only | kappa |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    total = None
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        synth_folder(tmp, objects=len(CATEGORIES), seed=SEED, grasps=GRASPS)
        for path in list_grasp_files(tmp):
            src = read_grasp_file(path)
            mesh = load_mesh(src)
            oracle = GraspOracle(mesh).label(src.transforms)
            phys = judge_grasps(mesh, src.transforms, object_info=src.object_info)
            c = confusion(phys.success, oracle)
            total = c if total is None else total + c
            kappa = "-" if np.isnan(c.kappa) else f"{c.kappa:.2f}"
            lines.append(
                f"| {src.category} | {phys.n_pieces} | {phys.decompose_seconds:.0f} | "
                f"{oracle.mean():.2f} | {phys.success.mean():.2f} | {c.fn} | {c.fp} | {kappa} |"
            )
    if total is not None:
        lines.append(
            f"| all | | | {(total.tp + total.fn) / total.n:.2f} | "
            f"{(total.tp + total.fp) / total.n:.2f} | {total.fn} | {total.fp} | "
            f"{total.kappa:.2f} |"
        )
    lines += ["", f"({time.perf_counter() - t0:.0f} s in all.)", ""]
    return lines
