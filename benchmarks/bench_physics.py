"""The physics judge (acbins.sim): cost per grasp and per object, and agreement with FleX on the
real Acronym mug (`acbins check-labels ../shared/fixtures/acronym --judge physics`)."""

from __future__ import annotations

import numpy as np

from benchmarks.bench_oracle import SAMPLE
from benchmarks.common import repeat

ACRONYM_GRASPS = 17_700_000
ACRONYM_OBJECTS = 8_872
N_TIMED = 200  # grasps per timed run
CLUSTER_CORES = 1000


def _mug():
    from acbins.sources.acronym import load_mesh, read_grasp_file

    files = sorted((SAMPLE / "grasps").glob("*.h5"))
    if not files:
        return None
    src = read_grasp_file(files[0])
    return src, load_mesh(src)


def run() -> list[str]:
    from acbins.grasps.check import check_source
    from acbins.sim.decompose import default_cache_dir
    from acbins.sim.judge import judge_grasps

    head = ["## Physics judge (MuJoCo shake test)", ""]
    found = _mug()
    if found is None:
        return [*head, f"(skipped: the sample is absent at {SAMPLE})", ""]
    src, mesh = found
    poses = src.transforms[np.random.default_rng(0).permutation(src.n_grasps)[:N_TIMED]]
    first = judge_grasps(mesh, poses[:4], object_info=src.object_info)  # decomposes or reads
    t = repeat(lambda: judge_grasps(mesh, poses, object_info=src.object_info), repeats=3,
               warmup=0)
    # the simulation alone, without the per-call scene build; CPU time of this process (the
    # machine is shared: wall time also counts the other users' work), and wall time beside it
    runs = [judge_grasps(mesh, poses, object_info=src.object_info) for _ in range(3)]
    ms = 1000 * float(np.median([r.sim_cpu_seconds for r in runs])) / N_TIMED
    ms_wall = 1000 * float(np.median([r.sim_seconds for r in runs])) / N_TIMED
    rate = 1000 / ms
    core_h = ACRONYM_GRASPS * ms / 1000 / 3600
    coacd_h = ACRONYM_OBJECTS * first.decompose_seconds / 3600
    lines = [
        *head,
        f"One core, the real Acronym mug ({len(mesh.faces)} faces, {first.n_pieces} CoACD "
        f"pieces), {N_TIMED} of its grasps; medians of 3 runs.",
        "",
        "| measure | value |",
        "|---|---:|",
        f"| MuJoCo steps per grasp (2 ms each) | {first.steps_per_grasp} |",
        f"| simulation per grasp, CPU time (wall time) | {ms:.1f} ms ({ms_wall:.1f} ms) |",
        f"| simulated grasps per second per core (aim: 50) | {rate:.0f} |",
        f"| judge_grasps call ({N_TIMED} grasps, scene build included) | {t.median:.2f} s |",
        f"| CoACD decomposition of this mesh (once, then cached in {default_cache_dir()}) | "
        f"{first.decompose_seconds:.0f} s |",
        f"| Acronym's 17.7 M grasps, simulation, one core | {core_h:.0f} core-hours |",
        f"| the same on this machine's 2 cores | {core_h / 2:.0f} h |",
        f"| the same on a {CLUSTER_CORES}-core cluster | {core_h / CLUSTER_CORES * 60:.0f} min |",
        f"| CoACD for 8,872 objects at this mesh's cost, one core | {coacd_h:.0f} core-hours |",
        "",
    ]
    report = check_source(SAMPLE, judge="physics")
    oracle = check_source(SAMPLE).agreement.overall
    c = report.agreement.overall
    lines += [
        "Agreement with FleX's labels, all 2000 grasps of the mug "
        "(`acbins check-labels ../shared/fixtures/acronym --judge physics|oracle`):",
        "",
        "| judge | tp | fp | fn | tn | accuracy | balanced accuracy | kappa | recall on FleX "
        "successes | recall on FleX failures |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, k in (("physics", c), ("oracle", oracle)):
        lines.append(
            f"| {name} | {k.tp} | {k.fp} | {k.fn} | {k.tn} | {k.accuracy:.3f} | "
            f"{k.balanced_accuracy:.3f} | {k.kappa:.3f} | {k.recall:.3f} | {k.specificity:.3f} |"
        )
    lines += [
        "",
        "Motion measures against FleX's fields of the same name (Spearman rank correlation over "
        "the grasps both simulated; the units are metres and radians, but the protocols differ, "
        "so only the order is compared):",
        "",
        "| measure | Spearman | ours (median) | FleX (median) |",
        "|---|---:|---:|---:|",
    ]
    for name, m in report.motion.items():
        rho = "-" if m["spearman"] is None else f"{m['spearman']:.3f}"
        lines.append(f"| {name} | {rho} | {m['ours_median']:.4f} | {m['flex_median']:.4f} |")
    lines += ["", f"Grasps per reason: {report.reasons}.", ""]
    lines += _sensitivity(src, mesh)
    return lines


def _sensitivity(src, mesh) -> list[str]:
    """Balanced accuracy on the whole mug when one parameter changes: the contact impedance
    (the one parameter chosen by looking at this mug), the finger force (datasheet: 70 N
    continuous, 140 N maximum), and the shake (gravity; the axes of an earlier version)."""
    from acbins.grasps.agreement import confusion
    from acbins.sim.judge import judge_grasps
    from acbins.sim.model import SceneParams
    from acbins.sim.protocol import ShakeParams

    rows = [
        ("default: solimp 0.9-0.95 (MuJoCo's), 70 N", SceneParams(), None),
        ("solimp 0.95-0.99", SceneParams(contact_solimp=(0.95, 0.99, 0.001, 0.5, 2.0)), None),
        ("solimp 0.99-0.999", SceneParams(contact_solimp=(0.99, 0.999, 0.001, 0.5, 2.0)), None),
        ("finger force 140 N (the hand's maximum)", SceneParams(finger_force=140.0), None),
        ("contact time constant 0.02 s (MuJoCo's)", SceneParams(solref_timeconst=0.02), None),
        ("no gravity (shaking only)", SceneParams(), ShakeParams(gravity=False)),
        ("shake along the vertical, turn about the hand's y", SceneParams(),
         ShakeParams(linear_axis="vertical", angular_axis="binormal")),
    ]
    lines = [
        "Sensitivity (all 2000 grasps of the mug, one change at a time). The contact impedance "
        "was chosen among the first three rows by this table; nothing else was set by looking "
        "at the mug's labels:",
        "",
        "| scene | balanced accuracy | kappa | predicted success rate (FleX: "
        f"{src.success.mean():.3f}) |",
        "|---|---:|---:|---:|",
    ]
    for name, params, shake in rows:
        r = judge_grasps(mesh, src.transforms, object_info=src.object_info, scene=params,
                         shake=shake)
        c = confusion(r.success, src.success)
        lines.append(f"| {name} | {c.balanced_accuracy:.3f} | {c.kappa:.3f} | "
                     f"{c.predicted_positive_rate:.3f} |")
    return [*lines, ""]
