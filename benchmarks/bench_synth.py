"""`acbins synth` seconds per object and the success fractions of the built-in objects."""

from __future__ import annotations

import statistics
import tempfile
from collections import Counter

import numpy as np

N_OBJECTS = 50


def run() -> list[str]:
    from acbins.synth.build import synth_folder

    with tempfile.TemporaryDirectory() as tmp:
        report = synth_folder(f"{tmp}/src", objects=N_OBJECTS, seed=0)
    secs = [o.seconds for o in report.objects]
    frac = report.success_fractions
    cats = Counter(o.category for o in report.objects)
    q = np.quantile(frac, [0, 0.1, 0.5, 0.9, 1]) if len(frac) else [np.nan] * 5
    in_band = int(((frac >= 0.4) & (frac <= 0.8)).sum())
    return [
        "## Synth",
        "",
        f"`acbins synth OUT --objects {N_OBJECTS} --seed 0` (through `synth_folder`, one process, "
        f"2000 oracle-labelled grasps per object): {len(report.objects)} objects of {len(cats)} "
        f"categories, {len(report.failures)} failures.",
        "",
        "| s/object median | s/object max | success min | p10 | median | p90 | max | in 40-80% |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
        f"| {statistics.median(secs):.3f} | {max(secs):.3f} | "
        + " | ".join(f"{x:.3f}" for x in q)
        + f" | {in_band}/{len(frac)} |",
        "",
        "Categories: " + ", ".join(f"{k} {v}" for k, v in sorted(cats.items())) + ".",
        "",
    ]
