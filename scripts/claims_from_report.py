"""Claims, intervals and verdicts (acbins.evaluate.claims) of an existing report.json.

    python scripts/claims_from_report.py docs/evaluation/full/report.json [--out claims.md]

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
    from acbins.evaluate.run import EvalResult

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="write the markdown here")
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
    text = "\n".join(lines) + "\n"
    if args.out is not None:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
