"""The physics judge (acbins.sim) on the two real Acronym objects (the mug, on which one
parameter was once chosen, and the table, held out): cost per grasp with the agreement beside
it, the per-object agreement with FleX (`acbins check-labels ../shared/fixtures/acronym
../shared/fixtures/acronym-table --judge physics`), and the sensitivity table on both objects
with the leave-one-out choice of the contact impedance.

`python benchmarks/bench_physics.py --speed-only` prints only the speed rows; run with an older
checkout first on ``PYTHONPATH`` it measures that version on the same grasps (BENCHMARKS.md's
before/after)."""

from __future__ import annotations

import sys
import time

import numpy as np

from benchmarks.bench_oracle import SAMPLE

TABLE = SAMPLE.parent / "acronym-table"
OBJECTS = {"Mug": SAMPLE, "Table": TABLE}
ACRONYM_GRASPS = 17_700_000
N_TIMED = 400  # grasps per object for the speed rows (a fixed seeded subset)
N_SENS = 500  # grasps per object for the sensitivity rows (a fixed seeded subset)


def _load(root):
    from acbins.sources.acronym import load_mesh, read_grasp_file

    files = sorted((root / "grasps").glob("*.h5"))
    if not files:
        return None
    src = read_grasp_file(files[0], root=root)
    return src, load_mesh(src)


def subset(n_grasps: int, n: int) -> np.ndarray:
    """The fixed grasp subset of every physics measurement here (seed 0, sorted)."""
    return np.sort(np.random.default_rng(0).permutation(n_grasps)[:n])


def speed_rows() -> list[str]:
    """CPU time per grasp on the same seeded grasps of both objects, agreement beside it."""
    from acbins.grasps.agreement import confusion
    from acbins.sim.judge import PhysicsJudge

    lines = [
        "| object | CoACD pieces | steps, full protocol | steps simulated (mean) | CPU ms a "
        "grasp | grasps/s per core | balanced accuracy on these grasps |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, root in OBJECTS.items():
        found = _load(root)
        if found is None:
            lines.append(f"| {name} | (absent at {root}) | | | | | |")
            continue
        src, mesh = found
        idx = subset(src.n_grasps, N_TIMED)
        judge = PhysicsJudge(mesh, object_info=src.object_info)
        runs = [judge.judge(src.transforms[idx]) for _ in range(3)]
        cpu = float(np.median([r.sim_cpu_seconds for r in runs]))
        r = runs[0]
        steps = getattr(r, "steps_run", None)
        mean_steps = f"{np.mean(steps):.0f}" if steps is not None else f"{r.steps_per_grasp}"
        known = getattr(r, "known", np.ones(len(idx), bool))
        c = confusion(r.success[known], src.success[idx][known])
        lines.append(f"| {name} | {r.n_pieces} | {r.steps_per_grasp} | {mean_steps} | "
                     f"{1000 * cpu / len(idx):.2f} | {len(idx) / cpu:.0f} | "
                     f"{c.balanced_accuracy:.3f} |")
    return lines


def run() -> list[str]:
    from acbins.grasps.check import check_source

    head = ["## Physics judge (MuJoCo shake test) on the two real Acronym objects", ""]
    roots = [r for r in OBJECTS.values() if (r / "grasps").is_dir()]
    if not roots:
        return [*head, f"(skipped: the fixtures are absent at {SAMPLE.parent})", ""]
    lines = [*head, f"Speed: one core, the same {N_TIMED} seeded grasps of each object "
             "(`benchmarks.bench_physics.subset`), CPU time of the simulation (scene built "
             "once), median of 3 runs:", "", *speed_rows(), ""]
    t0 = time.process_time()
    report = check_source(roots, judge="physics")
    lines += [
        "Agreement with FleX's labels, all grasps of both objects (`acbins check-labels "
        "../shared/fixtures/acronym ../shared/fixtures/acronym-table --judge physics`; "
        f"{time.process_time() - t0:.0f} s CPU including the oracle):",
        "",
        "| object | physics BA | kappa | recall on FleX successes | specificity | oracle BA | "
        "unknown |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for oid, c in report.agreement.per_object.items():
        o = report.oracle.get(oid)
        lines.append(f"| {oid.split('_')[0]} | {c.balanced_accuracy:.3f} | {c.kappa:.3f} | "
                     f"{c.recall:.3f} | {c.specificity:.3f} | {o.balanced_accuracy:.3f} | "
                     f"{report.unknown.get(oid, 0)} |")
    lines += ["", f"Grasps per reason: {report.reasons}; re-run at a smaller step: "
              f"{report.cost.get('reruns', 0)}.", "",
              "| measure | Spearman with FleX's (both objects) | ours (median) | FleX (median) |",
              "|---|---:|---:|---:|"]
    for name, m in report.motion.items():
        rho = "-" if m["spearman"] is None else f"{m['spearman']:.3f}"
        lines.append(f"| {name} | {rho} | {m['ours_median']:.4f} | {m['flex_median']:.4f} |")
    lines += ["", *sensitivity(), ""]
    return lines


SOLIMPS = {
    "solimp 0.9-0.95 (MuJoCo's default)": (0.9, 0.95, 0.001, 0.5, 2.0),
    "solimp 0.95-0.99": (0.95, 0.99, 0.001, 0.5, 2.0),
    "solimp 0.99-0.999": (0.99, 0.999, 0.001, 0.5, 2.0),
}


def sensitivity() -> list[str]:
    """Balanced accuracy on both objects (a fixed subset of each) when one parameter changes,
    and the leave-one-out choice of the contact impedance (the one parameter ever chosen by
    agreement): chosen on one object, scored on the other."""
    from acbins.grasps.agreement import confusion
    from acbins.sim.judge import PhysicsJudge
    from acbins.sim.model import SceneParams
    from acbins.sim.protocol import ShakeParams

    rows = [(k, SceneParams(contact_solimp=v), None) for k, v in SOLIMPS.items()]
    rows += [
        ("finger force 140 N (the hand's maximum)", SceneParams(finger_force=140.0), None),
        ("contact time constant 0.02 s (MuJoCo's)", SceneParams(solref_timeconst=0.02), None),
        ("time step 1 ms (contact time constant 2 ms)",
         SceneParams(timestep=0.001, solref_timeconst=0.002), None),
        ("no gravity (shaking only)", SceneParams(), ShakeParams(gravity=False)),
        ("shake along the vertical, turn about the hand's y", SceneParams(),
         ShakeParams(linear_axis="vertical", angular_axis="binormal")),
    ]
    data = {n: _load(r) for n, r in OBJECTS.items()}
    data = {n: d for n, d in data.items() if d is not None}
    scores: dict[str, dict[str, float]] = {}
    out = [f"Sensitivity ({N_SENS} seeded grasps of each object, one change at a time; "
           "balanced accuracy, unknown outcomes left out):", "",
           "| scene | " + " | ".join(f"{n} BA | {n} predicted success" for n in data) + " |",
           "|---|" + "---:|---:|" * len(data)]
    for label, params, shake in rows:
        cells = []
        for n, (src, mesh) in data.items():
            idx = subset(src.n_grasps, N_SENS)
            r = PhysicsJudge(mesh, object_info=src.object_info, scene=params,
                             shake=shake).judge(src.transforms[idx])
            c = confusion(r.success[r.known], src.success[idx][r.known])
            scores.setdefault(label, {})[n] = c.balanced_accuracy
            cells.append(f"{c.balanced_accuracy:.3f} | {c.predicted_positive_rate:.3f}")
        out.append(f"| {label} | " + " | ".join(cells) + " |")
    if len(data) == 2:
        a, b = list(data)
        out += ["", "Leave-one-out choice of the contact impedance (the best of the three "
                "solimp rows on one object, scored on the other):", "",
                "| chosen on | chosen | its BA there | BA on the other object |",
                "|---|---|---:|---:|"]
        for fit, other in ((a, b), (b, a)):
            best = max(SOLIMPS, key=lambda k: scores[k][fit])
            out.append(f"| {fit} | {best} | {scores[best][fit]:.3f} | "
                       f"{other}: {scores[best][other]:.3f} |")
    return out


if __name__ == "__main__":
    if "--speed-only" in sys.argv:
        print("\n".join(speed_rows()))
    else:
        print("\n".join(run()))
