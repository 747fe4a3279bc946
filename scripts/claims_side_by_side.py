"""The claims of several evaluated study cells in one table, a column per cell.

    python scripts/claims_side_by_side.py NAME=path/report.json [NAME=...] [--out claims.md]

Each cell's claim rows are read from its ``report.json`` (``claims``: every claim with its
interval at every level and the verdict on the one that matches the cell's split,
acbins.evaluate.claims); nothing is recomputed. A claim a cell could not measure reads "not
measured" there. Used by docs/experiments/fair-comparison/study (issue 25) to put the physics
and oracle worlds side by side.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from acbins.evaluate.claims import side_by_side


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("cells", nargs="+", metavar="NAME=REPORT", help="a cell and its report.json")
    ap.add_argument("--out", type=Path, help="write the markdown here (default: print it)")
    args = ap.parse_args(argv)
    columns = {}
    for cell in args.cells:
        name, sep, path = cell.partition("=")
        if not sep or not name:
            ap.error(f"{cell!r}: expected NAME=path/report.json")
        try:
            columns[name] = json.loads(Path(path).read_text())["claims"]
        except (OSError, ValueError, KeyError) as e:
            print(f"error: {path}: no claims to read ({type(e).__name__}: {e})", file=sys.stderr)
            return 2
    text = "\n".join(side_by_side(columns)) + "\n"
    if args.out:
        args.out.write_text(text)
    else:
        print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
