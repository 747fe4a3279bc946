"""Claims, intervals and verdicts (acbins.evaluate.claims) of an existing report.json.

    python scripts/claims_from_report.py docs/evaluation/full/report.json [--out claims.md]
        [--compare METHOD_A METHOD_B METRIC ...] [--held-out objects|categories]

Reads the per-object numbers a report already holds (no model is run, nothing is resampled but
the objects, seeds and categories of the bootstrap), so a report written before the claims
existed gets them too. Its runs are pooled the way the runner would pool them: by
``runs["seed_groups"]`` when the report has it, else every GoNet run is its own model (older
reports: one seed each); each run is counted once (acbins.evaluate.claims.run_key), and runs
are paired by training seed where the report records them (``runs["ids"]``, since issue 25).
Every claim gets its interval at every level (acbins.evaluate.design) and the verdict of the
one that matches the question: two-level, or categories with ``--held-out categories`` (the
report's own ``heldout`` by default). Reports with equal-budget records (issue 25) also get
that section, recomputed from their trials' records (acbins.evaluate.budget.method_curves), so
a report gets the current rules of that aggregation; ``--budget-plot PATH`` redraws its
``budget.png`` from them.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _ids_from_configs(runs: dict, runs_dir: Path) -> dict:
    """``runs["ids"]`` (training seeds only) of an older report, from the run folders' configs:
    a checkpoint ``.../NAME/last.pt`` is ``runs_dir/NAME/config.json``'s ``train.seed``."""

    def seed(ckpt: str) -> int | None:
        cfg = runs_dir / Path(ckpt).parent.name / "config.json"
        if not cfg.is_file():
            raise ValueError(f"{cfg}: no config.json for {ckpt}")
        return json.loads(cfg.read_text()).get("train", {}).get("seed")

    gn = [runs["graspnet"], *runs.get("graspnet_seeds", [])]
    sfx = [""] + [f"#{j}" for j in range(2, len(gn) + 1)]
    return {
        "gonet": {lab: {"checkpoint": p, "train_seed": seed(p)}
                  for lab, p in runs.get("gonet", {}).items()},
        "graspnet": {f"graspnet{s}": {"checkpoint": p, "train_seed": seed(p)}
                     for s, p in zip(sfx, gn, strict=True)},
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from acbins.evaluate import budget as Bu
    from acbins.evaluate import claims as C
    from acbins.evaluate.design import LEVELS, compare
    from acbins.evaluate.intervals import verdict
    from acbins.evaluate.report import budget_markdown, budget_plot, judge_note
    from acbins.evaluate.run import EvalResult
    from acbins.seeds import Stream, rng_for

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="write the markdown here")
    ap.add_argument("--compare", nargs=3, action="append", default=[],
                    metavar=("A", "B", "METRIC"),
                    help="also: pooled method A minus B on METRIC, every interval")  # fmt: skip
    ap.add_argument("--held-out", choices=("objects", "categories"), default=None,
                    help="what the test objects are held out by (default: the report's)")
    ap.add_argument("--budget-plot", type=Path, default=None,
                    help="also redraw the equal-budget curves (budget.png) here")
    ap.add_argument("--runs-dir", type=Path, default=None,
                    help="reports before issue 25 record no training seeds: read each run's "
                    "seed from DIR/<its folder name>/config.json (pairs runs by seed)")
    args = ap.parse_args(argv)
    try:
        doc = json.loads(args.report.read_text())
        runs = dict(doc["runs"])
        runs.setdefault("seed_groups", {lab: lab for lab in runs.get("gonet", {})})
        if "ids" not in runs and args.runs_dir is not None:
            runs["ids"] = _ids_from_configs(runs, args.runs_dir)
        trials = doc.get("trials") or []
        budget = (Bu.method_curves(trials, doc["methods"])
                  if any(t.get("budget") for t in trials) else doc.get("budget") or {})
        res = EvalResult(config=doc["config"], runs=runs, methods=doc["methods"],
                         per_object=doc["per_object"], budget=budget,
                         categories=doc.get("categories") or {},
                         heldout=args.held_out or doc.get("heldout") or "objects")  # fmt: skip
    except (OSError, ValueError, KeyError) as e:
        print(f"{args.report}: not an acbins evaluate report.json ({e})", file=sys.stderr)
        return 2
    seed = int(res.config.get("seed", 0))
    lines = [f"# Claims of `{args.report}`", "",
             f"Recomputed from its per-object numbers by `python scripts/claims_from_report.py "
             f"{args.report}` (bootstrap seed {seed}).", "",
             judge_note(res.config), ""]  # fmt: skip
    lines += budget_markdown(res)
    lines += C.pooled_markdown(C.pooled_intervals(res, seed))
    rows = C.claims(res, seed)
    lines += C.markdown(rows) + C.by_category_markdown(rows)
    if args.compare:
        lines += ["", "## Comparisons asked on the command line", "",
                  "Every interval (acbins.evaluate.design); the verdict uses the "
                  f"{'categories' if res.heldout == 'categories' else 'two-level'} one. A "
                  "comparison that is one of the claims above has that claim's numbers.", "",
                  "| a | b | metric | a - b | " + " | ".join(LEVELS) + " | n objects | runs a/b | "
                  "verdict (a - b > 0) |", "|---" * (7 + len(LEVELS)) + "|"]  # fmt: skip
        objs = sorted({o for m in res.per_object.values() for o in m})
        pooled = C.groups(res.methods, res.runs.get("seed_groups"))
        for a, b, metric in args.compare:
            if a not in pooled or b not in pooled:
                print(f"--compare: {a!r} or {b!r} is not a pooled method of the report",
                      file=sys.stderr)  # fmt: skip
                return 2
            # the same question as a claim gets the claim's numbers, not a second bootstrap
            same = next((r for r in rows if (r["a"], r["b"], r["metric"], r["stat"])
                         == (a, b, metric, "diff")), None)  # fmt: skip
            if same is not None:
                ci = {"estimate": same["estimate"], "objects": same["objects"],
                      "intervals": same["intervals"], "paired": same["paired"],
                      "runs_a": same["seeds_a"], "runs_b": same["seeds_b"]}  # fmt: skip
            else:
                va = C.values(res.per_object, pooled[a], metric, objs)
                vb = C.values(res.per_object, pooled[b], metric, objs)
                cats = [res.categories.get(o, o.split("_", 1)[0]) for o in objs]
                ci = compare(va, vb, rng_for(Stream.BOOTSTRAP, seed, "compare", a, b, metric),
                             seeds_a=[C.train_seed(res.runs, m) for m in pooled[a]],
                             seeds_b=[C.train_seed(res.runs, m) for m in pooled[b]],
                             categories=cats)  # fmt: skip
            ivs = ci["intervals"]
            used = ivs["categories" if res.heldout == "categories" else "two_level"]
            cells = [f"[{x['lo']:+.4f}, {x['hi']:+.4f}]" for x in (ivs[lv] for lv in LEVELS)]
            lines.append(f"| {a} | {b} | {metric} | {ci['estimate']:+.4f} | "
                         + " | ".join(cells) + f" | {ci['objects']} | {ci['runs_a']}/"
                         f"{ci['runs_b']}{' paired' if ci['paired'] else ''} | "
                         f"{verdict(used['lo'], used['hi'], 0.0, strict=True)} |")  # fmt: skip
    if args.budget_plot is not None and budget_plot(res, args.budget_plot) is None:
        print(f"{args.report}: no equal-budget records to plot", file=sys.stderr)
    text = "\n".join(lines) + "\n"
    if args.out is not None:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
