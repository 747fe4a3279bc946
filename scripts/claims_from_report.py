"""Claims, intervals and verdicts (acbins.evaluate.claims) of an existing report.json.

    python scripts/claims_from_report.py docs/evaluation/full/report.json [--out claims.md]
        [--compare METHOD_A METHOD_B METRIC ...]

Reads the per-object numbers a report already holds (no model is run, nothing is resampled but
the objects and seeds of the bootstrap), so a report written before the claims existed gets
them too. Its runs are pooled the way the runner would pool them: by ``runs["seed_groups"]``
when the report has it, else every GoNet run is its own model (older reports: one seed each).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from acbins.evaluate import claims as C
    from acbins.evaluate.intervals import paired_bootstrap, verdict
    from acbins.evaluate.run import EvalResult
    from acbins.seeds import Stream, rng_for

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="write the markdown here")
    ap.add_argument("--compare", nargs=3, action="append", default=[],
                    metavar=("A", "B", "METRIC"),
                    help="also: pooled method A minus B on METRIC, paired interval")  # fmt: skip
    args = ap.parse_args(argv)
    try:
        doc = json.loads(args.report.read_text())
        runs = dict(doc["runs"])
        runs.setdefault("seed_groups", {lab: lab for lab in runs.get("gonet", {})})
        res = EvalResult(config=doc["config"], runs=runs, methods=doc["methods"],
                         per_object=doc["per_object"])  # fmt: skip
    except (OSError, ValueError, KeyError) as e:
        print(f"{args.report}: not an acbins evaluate report.json ({e})", file=sys.stderr)
        return 2
    seed = int(res.config.get("seed", 0))
    lines = [f"# Claims of `{args.report}`", "",
             f"Recomputed from its per-object numbers by `python scripts/claims_from_report.py "
             f"{args.report}` (bootstrap seed {seed}).", ""]  # fmt: skip
    lines += C.pooled_markdown(C.pooled_intervals(res, seed))
    lines += C.markdown(C.claims(res, seed))
    if args.compare:
        lines += ["", "## Comparisons asked on the command line", "",
                  "| a | b | metric | a - b | 95% interval | objects | verdict (a - b > 0) |",
                  "|---|---|---|---|---|---|---|"]  # fmt: skip
        objs = sorted({o for m in res.per_object.values() for o in m})
        pooled = C.groups(res.methods, res.runs.get("seed_groups"))
        for a, b, metric in args.compare:
            if a not in pooled or b not in pooled:
                print(f"--compare: {a!r} or {b!r} is not a pooled method of the report",
                      file=sys.stderr)  # fmt: skip
                return 2
            va = C.values(res.per_object, pooled[a], metric, objs)
            vb = C.values(res.per_object, pooled[b], metric, objs)
            ci = paired_bootstrap(va, vb, rng_for(Stream.BOOTSTRAP, seed, "compare", a, b, metric))
            lines.append(f"| {a} | {b} | {metric} | {ci['estimate']:+.4f} | [{ci['lo']:+.4f}, "
                         f"{ci['hi']:+.4f}] | {ci['objects']} | "
                         f"{verdict(ci['lo'], ci['hi'], 0.0, strict=True)} |")  # fmt: skip
    text = "\n".join(lines) + "\n"
    if args.out is not None:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
