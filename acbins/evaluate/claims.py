"""The GoNet paper's claims and issue 13's aims, each with its interval and verdict.

Every claim is a statistic of per-object values of two methods (or of one, for a level) that
the claim says is ``>= margin``; :mod:`acbins.evaluate.intervals` gives the paired per-object
bootstrap 95% interval (objects resampled, each method's training seeds resampled) and the
verdict (``holds`` only when the whole interval clears the margin).

Methods are pooled over training seeds: GoNet runs whose training settings differ only in the
seed (and where they ran: :data:`SEED_FREE`) are seeds of one model, named by the first one's
label (``y8p4``, ``y8p4#2`` -> ``y8p4``; the runner records the mapping as
``runs["seed_groups"]``, :func:`seed_groups`); a run of the same resolution with other settings
stays its own model. Repeated ``--graspnet`` runs (``graspnet``, ``graspnet#2``) are seeds of
one GraspNet (the runner refuses them when they differ in more than the seed).

The paper's claims are compared on the paper's own metric (REFERENCES.md): **top-k success**
(best 20 of 400 by the evaluator) for the success claims, the ratio kept for the bin claim,
the success-coverage AUC on the asked bins' targets for the coverage claim.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from acbins.evaluate.intervals import bootstrap_mean, paired_bootstrap, verdict
from acbins.seeds import Stream, rng_for

_SEED = re.compile(r"#\d+")
_GRASPNET_SEED = re.compile(r"^graspnet#\d+")
_LABEL = re.compile(r"\[([^\]]+)\]")
# training settings that do not make another model: the seed, and where / how it ran
SEED_FREE = ("seed", "out", "store", "device", "workers", "log_every")
POOLED_METRICS = ("ratio_kept", "success", "topk_success", "topk_success_physics", "coverage",
                  "auc")  # fmt: skip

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
     "ratio_kept", "gonet[{L}]/pca", "graspnet[{L}]/pca", "diff", 0.0,
     "paper, real world: 99.8% vs 8.6%"),
    ("auc_vs_filtered", "GoNet's success-coverage AUC at least GraspNet's on the same targets",
     "auc", "gonet[{L}]/pca", "graspnet[{L}]/pca", "diff", 0.0,
     "paper, simulation: every resolution but 16/8 above GraspNet"),
    ("aim_in_bin", "aim: GoNet's in-bin ratio at least 95%", "ratio_kept", "gonet[{L}]/pca",
     None, "level", 0.95, "issue 13 (paper: 99.8%)"),
    ("aim_coverage", "aim: GoNet's coverage at least 80% of GraspNet filtered to its bins",
     "coverage", "gonet[{L}]/pca", "graspnet[{L}]/pca", "ratio", 0.8, "issue 13"),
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


STRICT = ("pca_vs_random", "gonet_vs_graspnet", "kept_vs_filtered", "refined_vs_graspnet",
          "physics_vs_graspnet")  # fmt: skip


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


def groups(methods: Sequence[str], mapping: dict[str, str] | None = None) -> dict[str, list[str]]:
    """Pooled name -> its methods (one per training seed), in table order."""
    out: dict[str, list[str]] = {}
    for m in methods:
        out.setdefault(seed_group(m, mapping), []).append(m)
    return out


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


def claims(result: Any, seed: int = 0) -> list[dict[str, Any]]:
    """Every claim of :data:`CLAIMS` that the result's methods allow, per pooled GoNet
    resolution: estimate, 95% interval, objects, seeds per side and verdict."""
    objs = sorted({o for m in result.per_object.values() for o in m})
    mapping = result.runs.get("seed_groups")
    pooled = groups(result.methods, mapping)
    gonet = list(result.runs.get("gonet", {}))
    labels = list(dict.fromkeys(mapping[lab] if mapping else _SEED.sub("", lab) for lab in gonet))
    rows = []
    for lab in labels:
        for key, text, metric, a, b, stat, margin, source in CLAIMS:
            first = lab.split("#", 1)[0]
            ma, mb = a.format(L=lab, B=first), None if b is None else b.format(L=lab, B=first)
            if ma not in pooled or (mb is not None and mb not in pooled):
                continue
            va = values(result.per_object, pooled[ma], metric, objs)
            if not _finite_any(va):
                continue
            rng = rng_for(Stream.BOOTSTRAP, seed, key, lab)
            if mb is None:
                ci = bootstrap_mean(va, rng)
            else:
                vb = values(result.per_object, pooled[mb], metric, objs)
                if not _finite_any(vb):
                    continue
                ci = paired_bootstrap(va, vb, rng, stat)
            rows.append({
                "key": key, "resolution": lab, "claim": text, "metric": metric, "a": ma,
                "b": mb, "stat": stat, "margin": margin, "source": source,
                "seeds_a": len(pooled[ma]), "seeds_b": 0 if mb is None else len(pooled[mb]),
                "strict": key in STRICT,
                **ci, "verdict": verdict(ci["lo"], ci["hi"], margin, key in STRICT),
            })  # fmt: skip
    return rows


def _fmt(stat: str, metric: str, x: float) -> str:
    if not math.isfinite(x):
        return "-"
    if stat == "ratio":
        return f"{x:.2f}x"
    if metric == "auc":
        return f"{x:+.3f}" if stat == "diff" else f"{x:.3f}"
    return f"{100 * x:+.1f} pt" if stat == "diff" else f"{100 * x:.1f}%"


def markdown(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The claims table of ``report.md``."""
    lines = [
        "",
        "## Claims, with per-object paired bootstrap 95% intervals",
        "",
        "Each claim is `a - b > margin` (\"above\") or `a - b >= margin` (\"at least\"; a "
        "ratio `a / b`, or a level of `a`), on the metric of the paper's own protocol (top-k: "
        "the evaluator's best 20 of 400 samples). The interval resamples the held-out objects "
        "(paired: both methods the same objects) and each method's training seeds. **holds**: "
        "the whole interval clears the margin (for \"above\", lies strictly above it); **does "
        "not hold**: it lies wholly below (for \"above\", at or below); else "
        "**inconclusive**.",
        "",
        "| claim | GoNet | metric | estimate | 95% interval | margin | objects | seeds (a/b) | "
        "verdict | source |",
        "|---" * 10 + "|",
    ]
    for r in rows:
        st, me = r["stat"], r["metric"]
        iv = f"[{_fmt(st, me, r['lo'])}, {_fmt(st, me, r['hi'])}]"
        margin = _fmt(st, me, r["margin"]) if st != "level" else f"{100 * r['margin']:.0f}%"
        lines.append(
            f"| {r['claim']} | `{r['resolution']}` | {me} | {_fmt(st, me, r['estimate'])} | {iv} "
            f"| {margin} | {r['objects']} | {r['seeds_a']}/{r['seeds_b'] or '-'} | "
            f"**{r['verdict']}** | {r['source']} |"
        )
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


__all__ = ["CLAIMS", "POOLED_METRICS", "SEED_FREE", "claims", "groups", "markdown",
           "pooled_intervals", "pooled_markdown", "seed_group", "seed_groups", "seed_key",
           "values"]  # fmt: skip
