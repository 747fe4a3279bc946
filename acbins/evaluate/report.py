"""Writing an evaluation's report: ``report.md``, ``report.json`` and the PNGs.

``report.md`` holds the summary table (every method, every metric, averaged per object then
over objects), the GoNet paper's numbers beside ours where the paper has them (each labelled
with its source: most are from its *real-robot* experiments, so they are context, not targets),
the paper's simulation findings against ours, the per-object table and the settings. Every
report says who decided success (:func:`judge_note`: the oracle, the physics judge, or both)
and, with ``--judge-subset``, on which samples. PNGs: ``success_coverage.png``
(averaged success-over-coverage curves per method), ``ratio_kept.png`` and
``bin_success.png`` (success rate per 16 x 8 ground-truth bin of the kept samples, camera
frame: rows pitch, columns yaw).

With two or more GoNet runs, ``report.md`` also has a "Resolution ablation" section (one row
per run, for PCA and for random bins, with the paper's finding on resolutions beside it),
``report.json`` the same rows under ``ablation`` (null with one run) and ``ablation.png``
(success and ratio kept per resolution).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from acbins.bins import GROUND_TRUTH, BinSpec
from acbins.evaluate import budget as Bu
from acbins.evaluate import claims as C
from acbins.evaluate.methods import STRATEGIES
from acbins.evaluate.run import EvalResult
from acbins.evaluate.samples import write_samples

ORACLE_NOTE = (
    "Success is decided by the acbins grasp oracle (acbins.grasps.oracle.GraspOracle: "
    "collision, contact and friction-cone checks of the Panda gripper on the object's full "
    "mesh, in the object frame), the same oracle that labelled the built-in data; not by a "
    "physics simulation or a robot."
)
PHYSICS_NOTE = (
    "Success is decided by the physics judge (acbins.sim.PhysicsJudge: Acronym's shake test in "
    "MuJoCo, the gripper closed on the object's mesh and shaken, in the object frame); not by "
    "a robot."
)
BOTH_NOTE = (
    ORACLE_NOTE + " The physics judge (acbins.sim.PhysicsJudge, MuJoCo) also judges every "
    "trial's top-k grasps: the top-k success (physics) column."
)


def judge_note(config: dict[str, Any]) -> str:
    """Who decided success in an evaluation of ``config`` (its ``judge``) and on which samples
    (its ``judge_subset``): what every report and claims file states."""
    judge = config.get("judge", "oracle")
    note = {"physics": PHYSICS_NOTE, "both": BOTH_NOTE}.get(judge, ORACLE_NOTE)
    n = config.get("judge_subset")
    if n is None:
        return note
    return note + (
        f" Judged subset (--judge-subset {n}): per trial, the judge decided the first {n} kept "
        "samples in draw order (the same rule for every method) and the trial's top-k grasps; "
        f"success is the success rate of those {n} (all kept ones where fewer were kept), the "
        "AUC's precision at each threshold is theirs above it, draws per successful in-bin "
        "grasp is 1 / (kept per draw x that success rate), and success-coverage counts judged "
        "successes only and is measured only at budgets whose kept draws were all judged (up "
        f"to {n} kept; past that it is not measured, '-')."
    )


PAPER = "GoNet paper"
PAPER_CITATION = (
    "Weng, Lu, Lundell, Kragic: GoNet: An Approach-Constrained Generative Grasp Sampling "
    "Network (arXiv 2303.07972), its tables as reported there"
)
# The paper's numbers (REFERENCES.md): real-world table picking unless said otherwise.
PAPER_NUMBERS = {
    "ratio_kept": {"gonet": (0.998, f"{PAPER}, real world"),
                   "graspnet_filtered": (0.086, f"{PAPER}, real world")},
    "success": {"gonet": (0.84, f"{PAPER}, real-world table picking"),
                "graspnet": (0.58, f"{PAPER}, real-world table picking")},
}  # fmt: skip
PAPER_FINDINGS = (
    ("success: GoNet PCA bins minus GoNet random bin", "pca", "random", 0.07,
     f"{PAPER}, simulation (~7 points)"),
    ("success: GoNet PCA bins minus GraspNet", "pca", "graspnet", 0.08,
     f"{PAPER}, simulation (~8 points)"),
)  # fmt: skip
# REFERENCES.md, "GoNet (the seed)": the resolutions the paper studied and what it found.
PAPER_RESOLUTIONS = ("y4p1", "y4p2", "y8p1", "y8p4", "y16p1", "y16p8")  # yaw / pitch bins
PAPER_ABLATION = (
    "resolutions studied (yaw/pitch bins): 4/1, 4/2, 8/1, 8/4, 16/1, 16/8, with 8/4 used in "
    "the real world; high pitch resolutions did worse (bins in occluded regions)"
)
ABLATION_STRATEGIES = ("pca", "random")
ABLATION_COLUMNS = (
    ("ratio_kept", "ratio kept"),
    ("success", "success"),
    ("coverage", "coverage (2 cm, 10 deg)"),
    ("auc", "success-coverage AUC"),
    ("topk_success", "top-k success"),
)
COLUMNS = (
    ("ratio_kept", "ratio kept"),
    ("success", "success"),
    ("coverage", "coverage (2 cm, 10 deg)"),
    ("coverage_translation", "coverage (2 cm only)"),
    ("auc", "success-coverage AUC"),
    ("auc_translation", "AUC (2 cm only)"),
    ("topk_success", "top-k success"),
    ("topk_success_physics", "top-k success (physics)"),
    ("failed_trial", "failed trials"),
    ("targets", "targets per trial"),
)


def _cell(key: str, x: float | None) -> str:
    if key == "targets":  # a count: how much ground truth the asked bins hold
        return "-" if x is None or not math.isfinite(x) else f"{x:.1f}"
    return _num(x) if key.startswith("auc") else _pct(x)


def _family(method: str) -> str:
    if method.startswith("gonet"):
        return "gonet"
    if not method.startswith("graspnet"):
        return "baseline"  # acbins.evaluate.baselines: bin-mean, geometric
    return "graspnet" if "[" not in method else "graspnet_filtered"


def _pct(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{100 * x:.1f}%"


def _num(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.3f}"


def jsonable(x: Any) -> Any:
    """``x`` with NaN / inf as None and numpy scalars / arrays as Python values (strict JSON)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        return jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _paper_cell(method: str) -> str:
    """The paper's numbers for this method, with their source; the paper's GoNet (and its
    filtered GraspNet) used PCA bin selection, so only the ``/pca`` rows get them."""
    fam = _family(method)
    if fam == "baseline" or (fam != "graspnet" and not method.endswith("/pca")):
        return ""
    bits = []
    for key, label in (("ratio_kept", "kept"), ("success", "success")):
        hit = PAPER_NUMBERS[key].get(fam)
        if hit:
            bits.append(f"{label} {_pct(hit[0])} ({hit[1]})")
    return "; ".join(bits)


def _resolution(label: str) -> BinSpec:
    """The bin resolution of a GoNet run label (``y8p4``, or ``y8p4#2`` for a second run of
    the same resolution: see :func:`acbins.evaluate.methods.run_labels`)."""
    return BinSpec.parse(label.split("#", 1)[0])


def ablation(result: EvalResult) -> dict[str, Any] | None:
    """The resolution ablation: per strategy in :data:`ABLATION_STRATEGIES`, one row per GoNet
    run (sorted by yaw, then pitch bins) with its :data:`ABLATION_COLUMNS` metrics, plus the
    paper's finding; None with fewer than two GoNet runs (nothing to compare)."""
    labels = list(result.runs["gonet"])
    if len(labels) < 2:
        return None
    specs = {lab: _resolution(lab) for lab in labels}
    order = sorted(labels, key=lambda lab: (specs[lab].ny, specs[lab].np))  # stable: ties keep
    rows: dict[str, list[dict[str, Any]]] = {}
    for strategy in ABLATION_STRATEGIES:
        rows[strategy] = []
        for lab in order:
            spec = specs[lab]
            summ = result.summary.get(f"gonet[{lab}]/{strategy}", {})
            rows[strategy].append(
                {
                    "run": lab,
                    "ny": spec.ny,
                    "np": spec.np,
                    "bins": spec.n_bins,
                    "in_paper": spec.name in PAPER_RESOLUTIONS,
                    **{k: summ.get(k, math.nan) for k, _ in ABLATION_COLUMNS},
                    "trials": summ.get("trials", 0),
                }
            )
    return {"strategies": rows, "paper": {"finding": PAPER_ABLATION, "source": PAPER_CITATION}}


def _ablation_markdown(abl: dict[str, Any]) -> list[str]:
    lines = [
        "",
        "## Resolution ablation",
        "",
        f"GoNet per bin resolution (`yYpP`: Y yaw x P pitch bins). Paper ({PAPER_CITATION}): "
        f"{PAPER_ABLATION}.",
    ]
    heads = ["run", "yaw x pitch", "bins", "studied in paper"] + [h for _, h in ABLATION_COLUMNS]
    for strategy, rows in abl["strategies"].items():
        what = "PCA bins (+v2 and -v2)" if strategy == "pca" else f"{strategy} bin"
        lines += ["", f"### {what}", "", "| " + " | ".join(heads) + " |", "|---" * len(heads) + "|"]
        for r in rows:
            cells = [f"`{r['run']}`", f"{r['ny']} x {r['np']}", str(r["bins"]),
                     "yes" if r["in_paper"] else "no"]  # fmt: skip
            cells += [_num(r[k]) if k == "auc" else _pct(r[k]) for k, _ in ABLATION_COLUMNS]
            lines.append("| " + " | ".join(cells) + " |")
    return lines


def markdown(result: EvalResult) -> str:
    """The report's markdown text."""
    cfg = result.config
    s = result.summary
    lines = [
        "# acbins evaluate: approach-constrained grasp sampling on held-out objects",
        "",
        f"**{judge_note(cfg)}**",
        "",
        f"Store `{cfg['store']}`, objects `{cfg['objects']}` ({len(result.objects)} evaluated"
        f", {len(result.skipped)} skipped), up to {cfg['views']} views each, {cfg['samples']} "
        f"samples per method and view, top-k: best {cfg['topk']} of {cfg['topk_samples']}, "
        f"seed {cfg['seed']}. Coverage: a target is covered by a kept sample within "
        f"{100 * cfg['max_distance']:g} cm and {cfg['max_angle_deg']:g} degrees of approach "
        "(GoNet); the 2 cm only columns are 6-DOF GraspNet's translation-only variant. Metrics "
        "are averaged over each object's views, then over objects.",
        "",
        "## Summary (the paper's metrics)",
        "",
        "The paper's protocol: every method at the same number of draws "
        f"({cfg['samples']} per view); coverage and AUC count only kept samples, so they grow "
        "with how many a method keeps (see *Equal budgets* below for the same questions at "
        "equal draws and equal kept samples).",
        "",
        "| method | " + " | ".join(c[1] for c in COLUMNS) + " | trials | paper (source) |",
        "|---" * (len(COLUMNS) + 3) + "|",
    ]
    for m in result.methods:
        row = s.get(m, {})
        cells = [_cell(k, row.get(k)) for k, _ in COLUMNS]
        lines.append(
            f"| {m} | " + " | ".join(cells) + f" | {row.get('trials', 0)} | {_paper_cell(m)} |"
        )
    lines += [
        "",
        "`gonet[R]/S`: GoNet run R (its bin resolution) with bin selection S (pca: +v2 and -v2; "
        "random: one random bin; topdown: gravity's bin; topdown+pca: both). `graspnet`: "
        "unconstrained (every sample kept, every successful ground-truth grasp a target). "
        "`graspnet[R]/S`: GraspNet's samples filtered to the bins GoNet R was asked with S. "
        "A trial that keeps no sample is a failed trial (success 0). Targets per trial: the "
        "view's successful ground-truth grasps in bins overlapping the asked ones (how much "
        "the data holds there).",
        "",
        f"Paper numbers: {PAPER_CITATION}. Its success and kept numbers come from real-robot "
        "experiments (success by a real grasp, not our oracle): context, not a like-for-like "
        "comparison.",
        "",
        "## The paper's simulation findings, and ours",
        "",
        "The paper's success findings come from executing the evaluator's top 20 of 400 "
        "samples: compare them with the top-k column. The success of all kept samples is "
        "another metric (shown for reference); point estimates only, see the claims below for "
        "intervals.",
        "",
        "| comparison | ours, top-k success | ours, success of kept samples | paper (source) |",
        "|---|---|---|---|",
    ]
    labels = list(result.runs["gonet"])
    for text, a, b, paper, src in PAPER_FINDINGS:
        for lab in labels:
            cells = []
            for key in ("topk_success", "success"):
                mine = s.get(f"gonet[{lab}]/{a}", {}).get(key, math.nan)
                other = s.get("graspnet" if b == "graspnet" else f"gonet[{lab}]/{b}", {})
                d = mine - other.get(key, math.nan)
                cells.append("-" if not math.isfinite(d) else f"{100 * d:+.1f} points")
            lines.append(f"| {text} ({lab}) | {cells[0]} | {cells[1]} | {100 * paper:+.0f} "
                         f"points ({src}) |")  # fmt: skip
    lines += budget_markdown(result)
    lines += C.pooled_markdown(C.pooled_intervals(result, cfg.get("seed", 0)))
    rows = C.claims(result, cfg.get("seed", 0))
    lines += C.markdown(rows) + C.by_category_markdown(rows)
    abl = ablation(result)
    if abl is not None:
        lines += _ablation_markdown(abl)
    lines += ["", "## Per object (success of kept samples / ratio kept)", ""]
    objs = sorted({o for m in result.per_object.values() for o in m})
    if objs:
        lines.append("| method | " + " | ".join(f"`{o}`" for o in objs) + " |")
        lines.append("|---" * (len(objs) + 1) + "|")
        for m in result.methods:
            po = result.per_object.get(m, {})
            cells = [
                f"{_pct(po[o]['success'])} / {_pct(po[o]['ratio_kept'])}" if o in po else "-"
                for o in objs
            ]
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
    if result.skipped:
        lines += ["", "## Skipped objects", ""]
        lines += [f"- `{o}`: {why}" for o, why in result.skipped.items()]
    lines += [
        "",
        "## Runs",
        "",
        *(f"- GoNet {lab}: `{p}`" for lab, p in result.runs["gonet"].items()),
        f"- GraspNet: `{result.runs['graspnet']}`",
        f"- evaluator: `{result.runs['evaluator']}`",
        "",
        "Plots: `success_coverage.png`, `ratio_kept.png`, `bin_success.png`"
        + (", `ablation.png`" if abl is not None else "")
        + (", `budget.png`" if result.budget else "")
        + ". All numbers, per trial too, are in `report.json`.",
        "",
    ]
    return "\n".join(lines)


def _budget_rows(result: EvalResult) -> list[tuple[str, dict[str, Any]]]:
    """Per pooled method (seeds averaged, each run once) its equal-budget record: the mean
    over its runs of :func:`acbins.evaluate.budget.method_curves`."""
    out = []
    for g, members in C.groups(result.methods, result.runs.get("seed_groups")).items():
        recs = [result.budget[m] for m in members if m in result.budget]
        if not recs:
            continue
        rec: dict[str, Any] = {"runs": len(recs), "draw_budgets": recs[0]["draw_budgets"],
                               "kept_budgets": recs[0]["kept_budgets"]}  # fmt: skip
        for c in Bu.CURVES:
            # a budget some run never reached has no pooled value (a mean over the runs that
            # did would favour them)
            a = np.array([_arr(r[c]) for r in recs])
            rec[c] = np.where(np.isfinite(a).all(axis=0), a.mean(axis=0), np.nan)
            rec[f"{c}_objects"] = np.min([r[f"{c}_objects"] for r in recs], axis=0)
        for y in ("yield", "success_yield"):
            rec[y] = float(np.mean([r[y] for r in recs]))
        out.append((g, rec))
    return out


def budget_markdown(result: EvalResult) -> list[str]:
    """The equal-budget section: per pooled method, draws per (successful) in-bin grasp and
    coverage / success-coverage at the stated budgets, beside the paper's metrics."""
    rows = _budget_rows(result)
    if not rows:
        return []
    draws = Bu.DRAW_BUDGETS
    kept = Bu.KEPT_BUDGETS
    cols = [(c, "draws", b) for c in ("coverage", "success_coverage") for b in Bu.STATED_DRAWS]
    cols += [(c, "kept", b) for c in ("coverage", "success_coverage") for b in Bu.STATED_KEPT]
    head = [f"{'cov' if c == 'coverage' else 'succ-cov'} @{b} {w}" for c, w, b in cols]
    lines = [
        "",
        "## Equal budgets (issue 25)",
        "",
        "The paper's coverage and AUC (the summary above, *paper's metrics*) compare methods at "
        "one number of draws, where GoNet keeps nearly every sample and GraspNet filtered to "
        "its bins few. Here each method is measured on the same axis: coverage (2 cm, 10 deg) "
        "and success-coverage (covered by a kept sample the judge says succeeds) after `d` "
        "draws and after `k` kept samples, in draw order; a trial that kept fewer than `k` "
        "is left out at `k` (`reached`: objects with at least one such trial, fewest over the "
        "method's runs; `-` where one of the runs reached it on no object). Draws per in-bin "
        "grasp = 1 / (mean over objects of kept / draws); draws per successful in-bin grasp "
        "likewise. Means over each method's runs (seeds); "
        "intervals in the claims below. Curves: `budget.png`.",
        "",
        "| method | runs | draws per in-bin grasp | draws per successful in-bin grasp | "
        + " | ".join(head) + " |",
        "|---" * (4 + len(head)) + "|",
    ]
    for g, r in rows:
        cells = []
        for c, w, b in cols:
            grid = draws if w == "draws" else kept
            j = list(grid).index(b)
            x = r[f"{c}_{w}"][j]
            n = r[f"{c}_{w}_objects"][j]
            cells.append("-" if not math.isfinite(x) else f"{100 * x:.1f}% ({n})")
        per = [("-" if not r[y] > 0 else f"{1.0 / r[y]:.1f}") for y in ("yield", "success_yield")]
        lines.append(f"| {g} | {r['runs']} | {per[0]} | {per[1]} | " + " | ".join(cells) + " |")
    lines += ["", "Cells: the mean, and in brackets the objects that reached the budget."]
    return lines


def budget_plot(
    result: EvalResult, path: Path, families: tuple[str, ...] = ("/pca",)
) -> Path | None:
    """``budget.png``: coverage (solid) and success-coverage (dashed) against draws (log axis)
    and against kept samples, per pooled method whose name ends with one of ``families``
    (default the PCA rows) and unconstrained GraspNet. None when the result has no budgets."""
    rows = [(g, r) for g, r in _budget_rows(result) if g.endswith(families) or g == "graspnet"]
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for k, (g, r) in enumerate(rows):
        for ax, w in zip(axes, ("draws", "kept"), strict=True):
            x = np.asarray(r["draw_budgets" if w == "draws" else "kept_budgets"], dtype=float)
            for c, style in (("coverage", "-"), ("success_coverage", "--")):
                y = _arr(list(r[f"{c}_{w}"]))
                what = "coverage" if c == "coverage" else "success-coverage"
                ax.plot(x, y, style, marker=".", color=f"C{k % 10}", label=f"{g} ({what})")
    axes[0].set_xscale("log")
    axes[0].set_xlabel("draws (samples drawn)")
    axes[1].set_xlabel("kept samples (in the asked bins)")
    for ax in axes:
        ax.set_ylabel("fraction of targets (2 cm, 10 deg)")
        ax.set_ylim(0, None)
        ax.grid(alpha=0.3)
    axes[0].set_title("coverage against draws", fontsize=9)
    axes[1].set_title("coverage against kept samples", fontsize=9)
    axes[1].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _plots(result: EvalResult, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(result.runs["gonet"])
    paths = []

    # success over coverage: one panel per GoNet run, with GraspNet beside it, in a grid
    fig, axes = _grid(plt, len(labels), 5.0, 4.2, legend_width=2.6)
    for ax, lab in zip(axes, labels, strict=False):
        for k, strat in enumerate(STRATEGIES):
            for fam, style in (("gonet", "-"), ("graspnet", "--")):
                c = result.curves.get(f"{fam}[{lab}]/{strat}")
                if c:
                    # markers: a curve that never leaves one point still shows
                    name = "GoNet" if fam == "gonet" else "GraspNet filtered"
                    ax.plot(_arr(c["coverage"]), _arr(c["precision"]), style, marker=".",
                            ms=3, color=f"C{k}", label=f"{name}, {strat} bins")  # fmt: skip
        c = result.curves.get("graspnet")
        if c:
            ax.plot(_arr(c["coverage"]), _arr(c["precision"]), ":", color="k",
                    label="GraspNet, unconstrained")  # fmt: skip
        ax.set_xlabel("coverage (2 cm, 10 deg)")
        ax.set_ylabel("success rate (oracle)")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_title(f"GoNet run {lab}", fontsize=10)
        # outside the data, right of the panel: the curves start at the top left
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    fig.suptitle("success over coverage")
    fig.tight_layout()
    paths.append(out / "success_coverage.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    # ratio kept per method
    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * len(result.methods)), 4.5))
    vals = [result.summary.get(m, {}).get("ratio_kept", math.nan) for m in result.methods]
    colours = [f"C{0 if _family(m) == 'gonet' else 1}" for m in result.methods]
    ax.bar(range(len(vals)), np.nan_to_num(np.asarray(vals, dtype=float)), color=colours)
    ax.set_xticks(range(len(vals)), result.methods, rotation=70, ha="right", fontsize=7)
    ax.set_ylabel("ratio of samples in the asked bin(s)")
    ax.set_ylim(0, 1)
    fig.tight_layout()
    paths.append(out / "ratio_kept.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    # success per ground-truth bin: GraspNet, then each GoNet run over all its strategies
    groups = [("graspnet", ["graspnet"])] + [
        (f"gonet[{lab}] (all strategies)", [f"gonet[{lab}]/{s}" for s in STRATEGIES])
        for lab in labels
    ]
    fig, axes = _grid(plt, len(groups), 4.6, 3.4)
    for ax, (title, members) in zip(axes, groups, strict=False):
        n = sum(np.asarray(result.bins[m]["samples"]) for m in members if m in result.bins)
        k = sum(np.asarray(result.bins[m]["successes"]) for m in members if m in result.bins)
        n = np.asarray(n, dtype=float).reshape(GROUND_TRUTH.np, GROUND_TRUTH.ny)
        k = np.asarray(k, dtype=float).reshape(GROUND_TRUTH.np, GROUND_TRUTH.ny)
        rate = np.divide(k, n, out=np.full_like(n, np.nan), where=n > 0)
        im = ax.imshow(rate, vmin=0, vmax=1, cmap="viridis", aspect="auto", origin="upper")
        # one tick per bin, every other one labelled: bins are integers, never 2.5
        ax.set_xticks(range(GROUND_TRUTH.ny), [str(c) if c % 2 == 0 else ""
                                                for c in range(GROUND_TRUTH.ny)])
        ax.set_yticks(range(GROUND_TRUTH.np))
        ax.set_xlabel(f"yaw bin c_yaw (of {GROUND_TRUTH.ny})")
        ax.set_ylabel(f"pitch bin c_pitch (of {GROUND_TRUTH.np})")
        ax.set_title(title, fontsize=9)
        fig.colorbar(im, ax=ax, label="success rate")
    fig.tight_layout()
    paths.append(out / "bin_success.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    abl = ablation(result)
    if abl is not None:
        paths.append(_ablation_plot(plt, abl, out / "ablation.png"))
    b = budget_plot(result, out / "budget.png")
    if b is not None:
        paths.append(b)
    return paths


def _ablation_plot(plt: Any, abl: dict[str, Any], path: Path) -> Path:
    """Success and ratio kept per resolution, side by side, one panel per strategy."""
    strategies = list(abl["strategies"])
    fig, axes = _grid(plt, len(strategies), 5.0, 4.0)
    for ax, strategy in zip(axes, strategies, strict=False):
        rows = abl["strategies"][strategy]
        x = np.arange(len(rows))
        for k, (key, label) in enumerate((("success", "success"), ("ratio_kept", "ratio kept"))):
            vals = np.nan_to_num(np.asarray([r[key] for r in rows], dtype=float))
            ax.bar(x + (k - 0.5) * 0.4, vals, width=0.4, color=f"C{k}", label=label)
        ax.set_xticks(x, [f"{r['run']}\n({r['bins']} bins)" for r in rows], fontsize=8)
        ax.set_ylim(0, 1)
        ax.set_ylabel("fraction")
        ax.set_title(f"GoNet per resolution, {strategy} bins", fontsize=9, pad=18)
        # above the panel, outside the bars (they reach 1.0)
        ax.legend(fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2,
                  frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _grid(
    plt: Any, n: int, width: float, height: float, *, cols: int = 3, legend_width: float = 0.0
) -> tuple[Any, list[Any]]:
    """A figure of ``n`` panels in rows of at most ``cols`` (not one long strip), each
    ``width`` x ``height`` inches plus ``legend_width`` for a legend beside it; the panels in
    order (unused grid cells hidden)."""
    cols = max(1, min(cols, n))
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=((width + legend_width) * cols, height * rows),
                             squeeze=False)  # fmt: skip
    flat = list(axes.ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def _arr(x: list[float | None]) -> np.ndarray:
    return np.asarray([np.nan if v is None else v for v in x], dtype=float)


def write_report(result: EvalResult, out_dir: str | Path) -> dict[str, Path]:
    """Write ``report.md``, ``report.json`` and the PNGs into ``out_dir`` (created), and the
    saved samples (``samples/``, :mod:`acbins.evaluate.samples`) when the result has them;
    returns their paths by name."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"note": judge_note(result.config),
           "paper": {"numbers": PAPER_NUMBERS, "source": PAPER_CITATION},
           **result.as_dict(), "ablation": ablation(result),
           "pooled": C.pooled_intervals(result, result.config.get("seed", 0)),
           "claims": C.claims(result, result.config.get("seed", 0))}  # fmt: skip
    paths = {"json": out / "report.json", "md": out / "report.md"}
    paths["json"].write_text(json.dumps(jsonable(doc), indent=1, allow_nan=False))
    paths["md"].write_text(markdown(result))
    for p in _plots(result, out):
        paths[p.stem] = p
    if result.samples:  # --save-samples: samples/index.json and one .npz per object
        paths["samples"] = write_samples(out, result.samples)
    return paths


__all__ = [
    "ORACLE_NOTE",
    "PAPER_ABLATION",
    "PAPER_NUMBERS",
    "PAPER_RESOLUTIONS",
    "ablation",
    "jsonable",
    "judge_note",
    "markdown",
    "write_report",
]
