"""The GoNet paper's claims, issue 13's aims and their fair versions (issue 25), each with its
intervals and verdict.

Every claim is a statistic of per-object values of two methods (or of one, for a level) that
the claim says is ``>= margin`` (or ``> margin``: :data:`STRICT`);
:mod:`acbins.evaluate.design` gives its 95% interval at every level of the design (objects,
seeds, two-level, categories) and the verdict uses the one that matches the question
(two-level on a split by object, categories on a split by category; the row names it):
``holds`` only when that whole interval clears the margin.

Methods are pooled over training seeds: GoNet runs whose training settings differ only in the
seed (and where they ran: :data:`SEED_FREE`) are seeds of one model, named by the first one's
label (``y8p4``, ``y8p4#2`` -> ``y8p4``; the runner records the mapping as
``runs["seed_groups"]``, :func:`seed_groups`); a run of the same resolution with other settings
stays its own model. Repeated ``--graspnet`` runs (``graspnet``, ``graspnet#2``) are seeds of
one GraspNet (the runner refuses them when they differ in more than the seed). Each run is
counted once (:func:`run_key`); runs are paired by their training seed (``runs["ids"]``).

The paper's claims are compared on the paper's own metric (REFERENCES.md): **top-k success**
(best 20 of 400 by the evaluator) for the success claims, the ratio kept for the bin claim,
the success-coverage AUC on the asked bins' targets for the coverage claim. The fair versions
(:data:`FAIR_CLAIMS`) put the methods on equal budgets (:mod:`acbins.evaluate.budget`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from acbins.evaluate.design import LEVELS, by_category, compare, matched_level
from acbins.evaluate.intervals import bootstrap_mean, verdict
from acbins.seeds import Stream, rng_for

_SEED = re.compile(r"#\d+")
_GRASPNET_SEED = re.compile(r"^graspnet#\d+")
_LABEL = re.compile(r"\[([^\]]+)\]")
# training settings that do not make another model: the seed, and where / how it ran
SEED_FREE = ("seed", "out", "store", "device", "workers", "log_every")
POOLED_METRICS = ("ratio_kept", "success", "topk_success", "topk_success_physics", "coverage",
                  "auc", "yield", "success_yield", "coverage_k30", "coverage_k300")  # fmt: skip

# (key, text, metric, method a, method b (None: a level), stat, margin, source); keys in
# STRICT are "above" claims (a - b > margin), the others "at least" (>=)
# methods are templates: {L} the pooled GoNet model's label, {B} its resolution's first label
# (where the non-learned baselines run: once per resolution)
CLAIMS = (
    ("pca_vs_random", "GoNet: PCA bins above a random bin (top-k success)", "topk_success",
     "gonet[{L}]/pca", "gonet[{L}]/random", "diff", 0.0,
     "paper, simulation: about +7 points"),
    ("gonet_vs_graspnet", "GoNet (PCA bins) above unconstrained GraspNet (top-k success)",
     "topk_success", "gonet[{L}]/pca", "graspnet", "diff", 0.0,
     "paper, simulation: about +8 points"),
    ("kept_vs_filtered", "GoNet keeps more samples in the asked bins than GraspNet filtered",
     "ratio_kept", "gonet[{L}]/pca", "graspnet[{B}]/pca", "diff", 0.0,
     "paper, real world: 99.8% vs 8.6%"),
    ("auc_vs_filtered", "GoNet's success-coverage AUC at least GraspNet's on the same targets",
     "auc", "gonet[{L}]/pca", "graspnet[{B}]/pca", "diff", 0.0,
     "paper, simulation: every resolution but 16/8 above GraspNet"),
    ("aim_in_bin", "aim: GoNet's in-bin ratio at least 95%", "ratio_kept", "gonet[{L}]/pca",
     None, "level", 0.95, "issue 13 (paper: 99.8%)"),
    ("aim_coverage", "aim: GoNet's coverage at least 80% of GraspNet filtered to its bins",
     "coverage", "gonet[{L}]/pca", "graspnet[{B}]/pca", "ratio", 0.8, "issue 13"),
    ("aim_vs_bin_mean", "aim: GoNet's top-k success 10+ points above the per-bin mean grasp",
     "topk_success", "gonet[{L}]/pca", "bin-mean[{B}]/pca", "diff", 0.10, "issue 13"),
    ("aim_vs_geometric", "aim: GoNet's top-k success 10+ points above the geometric baseline",
     "topk_success", "gonet[{L}]/pca", "geometric[{B}]/pca", "diff", 0.10, "issue 13"),
    ("refined_vs_graspnet", "refined: GoNet (PCA) above GraspNet, both refined (top-k success)",
     "topk_success", "gonet[{L}]/pca+refine", "graspnet+refine", "diff", 0.0,
     "paper, simulation: about +8 points (6-DOF GraspNet refines)"),
    ("physics_vs_graspnet", "physics judge: GoNet (PCA) above GraspNet (top-k success)",
     "topk_success_physics", "gonet[{L}]/pca", "graspnet", "diff", 0.0,
     "paper, simulation: about +8 points"),
)  # fmt: skip


# The fair versions (issue 25): the same questions at equal budgets (acbins.evaluate.budget);
# GraspNet filtered to GoNet's bins may draw more than 400 (evaluate --graspnet-draws) so that
# it reaches GoNet's number of kept samples. Each is a ratio GoNet / GraspNet filtered.
FAIR_CLAIMS = (
    ("fair_draws_per_kept", "GoNet needs fewer draws per in-bin grasp than GraspNet filtered "
     "(ratio of in-bin grasps per draw)", "yield", "gonet[{L}]/pca", "graspnet[{B}]/pca",
     "ratio", 1.0, "fair version of kept_vs_filtered"),
    ("fair_draws_per_success", "GoNet needs fewer draws per successful in-bin grasp than "
     "GraspNet filtered (ratio of successful in-bin grasps per draw)", "success_yield",
     "gonet[{L}]/pca", "graspnet[{B}]/pca", "ratio", 1.0, "fair version of kept_vs_filtered"),
    ("fair_coverage_d400", "GoNet covers more than GraspNet filtered at 400 draws each",
     "coverage_d400", "gonet[{L}]/pca", "graspnet[{B}]/pca", "ratio", 1.0,
     "the paper's budget (draws); fair version of auc_vs_filtered"),
    ("fair_coverage_k30", "GoNet covers more than GraspNet filtered at 30 kept samples each",
     "coverage_k30", "gonet[{L}]/pca", "graspnet[{B}]/pca", "ratio", 1.0,
     "equal kept; fair version of auc_vs_filtered"),
    ("fair_coverage_k300", "GoNet covers more than GraspNet filtered at 300 kept samples each",
     "coverage_k300", "gonet[{L}]/pca", "graspnet[{B}]/pca", "ratio", 1.0,
     "equal kept; fair version of auc_vs_filtered"),
    ("fair_success_coverage_k30", "GoNet's success-coverage above GraspNet filtered's at 30 kept "
     "samples each", "success_coverage_k30", "gonet[{L}]/pca", "graspnet[{B}]/pca", "ratio", 1.0,
     "equal kept; fair version of auc_vs_filtered"),
    ("fair_success_coverage_k300", "GoNet's success-coverage above GraspNet filtered's at 300 "
     "kept samples each", "success_coverage_k300", "gonet[{L}]/pca", "graspnet[{B}]/pca",
     "ratio", 1.0, "equal kept; fair version of auc_vs_filtered"),
)  # fmt: skip

STRICT = ("pca_vs_random", "gonet_vs_graspnet", "kept_vs_filtered", "refined_vs_graspnet",
          "physics_vs_graspnet", *(c[0] for c in FAIR_CLAIMS))  # fmt: skip


def seed_key(train_config: dict[str, Any], ignore: Sequence[str] = ()) -> str:
    """What makes two runs the same model: their training settings but :data:`SEED_FREE` and
    the user's ``ignore`` (``acbins evaluate --pool-ignore``, recorded in the report)."""
    import json

    free = {*SEED_FREE, *ignore}
    return json.dumps({k: v for k, v in sorted(train_config.items()) if k not in free},
                      sort_keys=True, default=str)  # fmt: skip


def seed_groups(
    labels: Sequence[str], configs: Sequence[dict[str, Any]], ignore: Sequence[str] = ()
) -> dict[str, str]:
    """GoNet run label -> the label of its model (the first run with the same resolution and
    :func:`seed_key`)."""
    first: dict[tuple[str, str], str] = {}
    out = {}
    for lab, cfg in zip(labels, configs, strict=True):
        key = (lab.split("#", 1)[0], seed_key(cfg, ignore))
        out[lab] = first.setdefault(key, lab)
    return out


def seed_group(method: str, mapping: dict[str, str] | None = None) -> str:
    """The pooled name of a method: a GraspNet seed's ``#n`` removed, and its GoNet label
    replaced by its model's (``mapping``: :func:`seed_groups`; without one every ``#n`` label
    suffix is taken for a seed)."""
    method = _GRASPNET_SEED.sub("graspnet", method)
    if mapping is None:
        return _SEED.sub("", method)
    return _LABEL.sub(lambda m: f"[{mapping.get(m.group(1), m.group(1))}]", method, count=1)


_FILTERED = re.compile(r"^(graspnet(?:#\d+)?)\[([^\]#]+)(?:#\d+)?\](.*)$")


def run_key(method: str) -> str:
    """What makes two rows one run: GraspNet filtered to a resolution's bins is the same
    GraspNet run whichever GoNet run of that resolution asked them (reports before issue 25
    repeated it under every GoNet label: ``graspnet[y8p4#2]/pca`` is ``graspnet[y8p4]/pca``)."""
    m = _FILTERED.match(method)
    return f"{m.group(1)}[{m.group(2)}]{m.group(3)}" if m else method


def groups(methods: Sequence[str], mapping: dict[str, str] | None = None) -> dict[str, list[str]]:
    """Pooled name -> its methods (one per training run, **each run once**: see
    :func:`run_key`), in table order."""
    out: dict[str, list[str]] = {}
    seen: set[str] = set()
    for m in methods:
        if run_key(m) in seen:
            continue
        seen.add(run_key(m))
        out.setdefault(seed_group(m, mapping), []).append(m)
    return out


def train_seed(runs: dict[str, Any], method: str) -> Any:
    """The training seed of the run behind a method row (``runs["ids"]``, recorded since issue
    25), None when unknown (older reports) or when the method trains nothing (baselines)."""
    ids = runs.get("ids") or {}
    if method.startswith("gonet["):
        lab = _LABEL.search(method)
        return (ids.get("gonet", {}).get(lab.group(1)) or {}).get("train_seed") if lab else None
    if method.startswith("graspnet"):
        name = re.match(r"^graspnet(?:#\d+)?", method).group(0)
        return (ids.get("graspnet", {}).get(name) or {}).get("train_seed")
    return None


def values(per_object: dict[str, dict[str, dict[str, float]]], members: Sequence[str],
           metric: str, objects: Sequence[str]) -> np.ndarray:  # fmt: skip
    """``(seeds, objects)`` per-object values of ``metric`` (NaN where missing)."""
    rows = []
    for m in members:
        po = per_object.get(m, {})
        got = [po.get(o, {}).get(metric) for o in objects]  # None: NaN in a report.json
        rows.append([math.nan if x is None else float(x) for x in got])
    return np.asarray(rows, dtype=np.float64).reshape(len(members), len(objects))


def _finite_any(a: np.ndarray) -> bool:
    return bool(np.isfinite(a).any())


def pooled_intervals(result: Any, seed: int = 0) -> dict[str, dict[str, dict[str, float]]]:
    """Per pooled method and metric of :data:`POOLED_METRICS`: the mean over seeds and objects
    with its bootstrap 95% interval and the number of seeds."""
    objs = sorted({o for m in result.per_object.values() for o in m})
    out: dict[str, dict[str, dict[str, float]]] = {}
    for g, members in groups(result.methods, result.runs.get("seed_groups")).items():
        out[g] = {}
        for metric in POOLED_METRICS:
            a = values(result.per_object, members, metric, objs)
            if not _finite_any(a):
                continue
            rng = rng_for(Stream.BOOTSTRAP, seed, g, metric)
            out[g][metric] = {**bootstrap_mean(a, rng), "seeds": len(members)}
    return out


def claims(result: Any, seed: int = 0, heldout: str | None = None) -> list[dict[str, Any]]:
    """Every claim of :data:`CLAIMS` and :data:`FAIR_CLAIMS` that the result's methods allow,
    per pooled GoNet model: the estimate, its interval at every level of
    :data:`acbins.evaluate.design.LEVELS` (each run counted once; paired by training seed
    where both models have the same seeds), the level that matches the question
    (``interval``: two-level on a split by object, categories on a split by category;
    ``heldout`` overrides the result's) and the verdict on that interval alone."""
    objs = sorted({o for m in result.per_object.values() for o in m})
    mapping = result.runs.get("seed_groups")
    pooled = groups(result.methods, mapping)
    gonet = list(result.runs.get("gonet", {}))
    labels = list(dict.fromkeys(mapping[lab] if mapping else _SEED.sub("", lab) for lab in gonet))
    cats_of = getattr(result, "categories", None) or {}
    cats = [cats_of.get(o, o.split("_", 1)[0]) for o in objs]  # built-in ids: Category_...
    held = heldout or getattr(result, "heldout", "objects") or "objects"
    level = matched_level(held)
    rows = []
    for lab in labels:
        for kind, table in (("paper", CLAIMS), ("fair", FAIR_CLAIMS)):
            for key, text, metric, a, b, stat, margin, source in table:
                first = lab.split("#", 1)[0]
                ma = a.format(L=lab, B=first)
                mb = None if b is None else b.format(L=lab, B=first)
                if ma not in pooled or (mb is not None and mb not in pooled):
                    continue
                va = values(result.per_object, pooled[ma], metric, objs)
                vb = None if mb is None else values(result.per_object, pooled[mb], metric, objs)
                if not _finite_any(va) or (vb is not None and not _finite_any(vb)):
                    continue
                rng = rng_for(Stream.BOOTSTRAP, seed, key, lab)
                how = {"stat": stat if mb is not None else "level",
                       "seeds_a": [train_seed(result.runs, m) for m in pooled[ma]],
                       "seeds_b": None if mb is None else
                       [train_seed(result.runs, m) for m in pooled[mb]]}  # fmt: skip
                c = compare(va, vb, rng, categories=cats, **how)
                iv = c["intervals"][level]
                strict = key in STRICT
                rows.append({
                    "key": key, "kind": kind, "resolution": lab, "claim": text,
                    "metric": metric, "a": ma, "b": mb, "stat": stat, "margin": margin,
                    "source": source, "seeds_a": c["runs_a"], "seeds_b": c["runs_b"],
                    "paired": c["paired"], "strict": strict, "estimate": c["estimate"],
                    "objects": c["objects"], "interval": level, "lo": iv["lo"], "hi": iv["hi"],
                    "intervals": c["intervals"],
                    "verdicts": {lv: verdict(x["lo"], x["hi"], margin, strict)
                                 for lv, x in c["intervals"].items()},
                    "verdict": verdict(iv["lo"], iv["hi"], margin, strict),
                    "by_category": by_category(va, vb, cats, **how),
                })  # fmt: skip
    return rows


def _fmt(stat: str, metric: str, x: float) -> str:
    if not math.isfinite(x):
        return "-"
    if stat == "ratio":
        return f"{x:.2f}x"
    if metric == "auc" or metric.endswith("yield"):
        return f"{x:+.3f}" if stat == "diff" else f"{x:.3f}"
    return f"{100 * x:+.1f} pt" if stat == "diff" else f"{100 * x:.1f}%"


_LEVEL_NAMES = {"objects": "objects", "seeds": "seeds (t)", "two_level": "two-level",
                "categories": "categories"}  # fmt: skip


def _fmt_iv(st: str, me: str, iv: dict[str, Any]) -> str:
    if not (math.isfinite(iv["lo"]) and math.isfinite(iv["hi"])):
        return "-"
    return f"[{_fmt(st, me, iv['lo'])}, {_fmt(st, me, iv['hi'])}] (n={iv['n']})"


def markdown(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The claims table of ``report.md`` and ``claims.md``: every interval, the one used."""
    lines = [
        "",
        "## Claims, with 95% intervals at every level of the design",
        "",
        "Each claim is `a - b > margin` (\"above\") or `a - b >= margin` (\"at least\"; a "
        "ratio `a / b`, or a level of `a`). *paper* rows are the paper's claims on its own "
        "protocol (top-k: the evaluator's best 20 of 400 samples; coverage and AUC at 400 draws "
        "each); *fair* rows ask the same questions at equal budgets (draws per in-bin grasp; "
        "coverage at equal draws and at equal kept samples). Every run is counted once; runs "
        "of two models with the same training seeds are paired by seed (they trained on the "
        "same objects). Intervals (acbins.evaluate.design): **objects** resamples the objects "
        "(these trained runs), **seeds** is a t interval over per-seed statistics (another "
        "training run), **two-level** resamples seeds then objects (the method), **categories** "
        "resamples categories, then objects, then seeds; n is the number of objects, seeds or "
        "categories. The verdict uses the interval named in *used* alone: **holds** when it "
        "clears the margin (for \"above\", strictly), **does not hold** when it lies wholly "
        "below, else **inconclusive**.",
        "",
        "| claim | kind | GoNet | metric | estimate | objects | seeds (t) | two-level | "
        "categories | used | margin | runs a/b | verdict | source |",
        "|---" * 14 + "|",
    ]
    for r in rows:
        st, me = r["stat"], r["metric"]
        ivs = r.get("intervals") or {r.get("interval", "two_level"): {
            "lo": r["lo"], "hi": r["hi"], "n": r["objects"]}}  # fmt: skip
        cells = [_fmt_iv(st, me, ivs[lv]) if lv in ivs else "-" for lv in LEVELS]
        margin = _fmt(st, me, r["margin"]) if st != "level" else f"{100 * r['margin']:.0f}%"
        paired = " paired" if r.get("paired") else ""
        lines.append(
            f"| {r['claim']} | {r.get('kind', 'paper')} | `{r['resolution']}` | {me} | "
            f"{_fmt(st, me, r['estimate'])} | " + " | ".join(cells) + f" | "
            f"{_LEVEL_NAMES.get(r.get('interval', ''), r.get('interval', ''))} | {margin} | "
            f"{r['seeds_a']}/{r['seeds_b'] or '-'}{paired} | **{r['verdict']}** | {r['source']} |"
        )
    return lines


def by_category_markdown(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The claims' estimates within each category (rows from :func:`claims`), and in how many
    categories the estimate is on the claim's side of its margin: the section of a report on a
    split by category. Only rows read on the categories interval (a split by category) that
    have ``by_category`` (not older reports) are listed; none: no section."""
    rows = [r for r in rows if r.get("interval") == "categories" and r.get("by_category")]
    if not rows:
        return []
    names = sorted({c for r in rows for c in r["by_category"]})
    n = len(names)
    lines = [
        "",
        "## Per category (point estimates)",
        "",
        f"Each claim's statistic within each of the {n} categories alone (the same runs, paired "
        "by seed, and objects as the claim; no interval), and in how many the estimate is on the "
        "claim's side of its margin (for \"above\", strictly). With so few categories the "
        f"**categories** interval is a bootstrap of few units ({n} categories have only "
        f"{math.comb(2 * n - 1, n)} distinct resamples), which tends to be too narrow for so "
        "few; this table shows whether the categories agree. "
        f"All {n} on one side is, as a sign test, one-sided p = {0.5 ** n:.3g}. The verdicts "
        "above are unchanged by it.",
        "",
        "| claim | GoNet | margin | " + " | ".join(f"{c}" for c in names) + " | on its side |",
        "|---" * (n + 4) + "|",
    ]
    for r in rows:
        st, me, margin = r["stat"], r["metric"], r["margin"]
        strict = r.get("strict", False)
        cells, side = [], 0
        for c in names:
            x = r["by_category"].get(c)
            est = math.nan if x is None else x["estimate"]
            ok = math.isfinite(est) and (est > margin if strict else est >= margin)
            side += ok
            cells.append("-" if x is None else f"{_fmt(st, me, est)} ({x['objects']})")
        mtxt = _fmt(st, me, margin) if st != "level" else f"{100 * margin:.0f}%"
        lines.append(f"| {r['claim']} | `{r['resolution']}` | {mtxt} | " + " | ".join(cells)
                     + f" | {side} of {len(r['by_category'])} |")  # fmt: skip
    return lines


def side_by_side(columns: dict[str, Sequence[dict[str, Any]]]) -> list[str]:
    """One row per claim (key and GoNet label), one column per study cell (``columns``: cell
    name -> that cell's claim rows, as :func:`claims` returns them): the estimate, the interval
    the cell's verdict uses, its name, and the verdict; "not measured" where a cell has no such
    claim (its metric was not measured there)."""
    order: dict[tuple[str, str], dict[str, Any]] = {}
    for rows in columns.values():
        for r in rows:
            order.setdefault((r["key"], r["resolution"]), r)
    names = list(columns)
    lines = ["| claim | kind | " + " | ".join(names) + " |", "|---" * (len(names) + 2) + "|"]
    for (key, lab), first in order.items():
        cells = []
        for name in names:
            r = next((x for x in columns[name] if x["key"] == key and x["resolution"] == lab),
                     None)  # fmt: skip
            if r is None:
                cells.append("not measured")
                continue
            st, me = r["stat"], r["metric"]
            iv = {"lo": r["lo"], "hi": r["hi"], "n": r["objects"]}
            if r.get("intervals") and r.get("interval") in r["intervals"]:
                iv = r["intervals"][r["interval"]]
            used = _LEVEL_NAMES.get(r.get("interval", ""), r.get("interval", ""))
            cells.append(f"{_fmt(st, me, r['estimate'])} {_fmt_iv(st, me, iv)} {used}: "
                         f"**{r['verdict']}**")  # fmt: skip
        lines.append(f"| {first['claim']} (`{lab}`) | {first.get('kind', 'paper')} | "
                     + " | ".join(cells) + " |")  # fmt: skip
    return lines


def pooled_markdown(pooled: dict[str, dict[str, dict[str, float]]]) -> list[str]:
    """A table of the pooled methods' means with their 95% intervals."""
    cols = [m for m in POOLED_METRICS if any(m in v for v in pooled.values())]
    lines = [
        "",
        "## Pooled over training seeds, with 95% intervals (objects and seeds resampled)",
        "",
        "| method | seeds | " + " | ".join(cols) + " |",
        "|---" * (len(cols) + 2) + "|",
    ]
    for g, ms in pooled.items():
        cells = []
        for c in cols:
            x = ms.get(c)
            if x is None or not math.isfinite(x["estimate"]):
                cells.append("-")
            elif c == "auc":
                cells.append(f"{x['estimate']:.3f} [{x['lo']:.3f}, {x['hi']:.3f}]")
            else:
                cells.append(f"{100 * x['estimate']:.1f}% [{100 * x['lo']:.1f}, "
                             f"{100 * x['hi']:.1f}]")  # fmt: skip
        seeds = max((x.get("seeds", 1) for x in ms.values()), default=0)
        lines.append(f"| {g} | {seeds} | " + " | ".join(cells) + " |")
    return lines


__all__ = ["CLAIMS", "FAIR_CLAIMS", "POOLED_METRICS", "SEED_FREE", "by_category_markdown",
           "claims", "groups", "markdown", "pooled_intervals", "pooled_markdown", "run_key",
           "seed_group", "seed_groups", "seed_key", "side_by_side", "train_seed",
           "values"]  # fmt: skip
