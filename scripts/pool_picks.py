"""Pool ``acbins pick`` runs that differ only in the models' training seed into one report.

    python scripts/pool_picks.py RUN_S0 RUN_S1 RUN_S2 --out DIR

(:func:`acbins.pick.report.pool`: run j's trials are seed j; the baselines come from the
first run.)"""

from __future__ import annotations

import argparse
from pathlib import Path

from acbins.pick.report import pool


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reports", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    print(pool(a.reports, a.out))


if __name__ == "__main__":
    main()
