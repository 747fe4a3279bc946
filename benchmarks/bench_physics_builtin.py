"""The geometric oracle against the physics judge on built-in objects (no FleX labels exist for
them): where the two judges differ. 50 built-in objects (every category 3 or 4 times), their
grasps as `acbins synth` makes them (antipodal and random candidates), labelled by both, summed
per category."""

from __future__ import annotations

import tempfile
import time

import numpy as np

GRASPS = 200
SEED = 0
OBJECTS = 50  # 3 or 4 of each of the 14 built-in categories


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
        f"`acbins synth OUT --objects {OBJECTS} --seed {SEED} --grasps {GRASPS}`, each grasp "
        "labelled by the oracle (`acbins.grasps.oracle`) and by the physics judge "
        "(`acbins.sim.judge_grasps`), summed per category. \"oracle only\": grasps the oracle "
        "accepts and the shake test drops; \"physics only\": the reverse; kappa: Cohen's, "
        "between the two judges. CoACD: convex pieces per object and seconds per object "
        "(computed once per mesh, then cached; 1 piece: the mesh is convex, or CoACD kept "
        "its hull). "
        "`scripts/physics_disagreements.py` draws a few of the \"oracle only\" grasps "
        "(docs/physics/disagreements.png).",
        "",
        "| category | objects | grasps | pieces (mean) | CoACD s (mean) | oracle success | "
        "physics success | oracle only | physics only | kappa |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    per: dict[str, dict] = {}
    total = None
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        synth_folder(tmp, objects=OBJECTS, seed=SEED, grasps=GRASPS)
        for path in list_grasp_files(tmp):
            src = read_grasp_file(path)
            mesh = load_mesh(src)
            oracle = GraspOracle(mesh).label(src.transforms)
            phys = judge_grasps(mesh, src.transforms, object_info=src.object_info)
            c = confusion(phys.success, oracle)
            total = c if total is None else total + c
            d = per.setdefault(src.category, {"n": 0, "c": None, "pieces": [], "s": []})
            d["n"] += 1
            d["c"] = c if d["c"] is None else d["c"] + c
            d["pieces"].append(phys.n_pieces)
            d["s"].append(phys.decompose_seconds)
    for cat in CATEGORIES:
        if cat not in per:
            continue
        d = per[cat]
        c = d["c"]
        kappa = "-" if np.isnan(c.kappa) else f"{c.kappa:.2f}"
        lines.append(
            f"| {cat} | {d['n']} | {c.n} | {np.mean(d['pieces']):.1f} | {np.mean(d['s']):.0f} | "
            f"{(c.tp + c.fn) / c.n:.2f} | {(c.tp + c.fp) / c.n:.2f} | {c.fn} | {c.fp} | {kappa} |"
        )
    if total is not None:
        lines.append(
            f"| all | {sum(d['n'] for d in per.values())} | {total.n} | | | "
            f"{(total.tp + total.fn) / total.n:.2f} | {(total.tp + total.fp) / total.n:.2f} | "
            f"{total.fn} | {total.fp} | {total.kappa:.2f} |"
        )
    lines += ["", f"({time.perf_counter() - t0:.0f} s in all.)", ""]
    return lines
