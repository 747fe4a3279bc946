"""`make bench`: run every benchmark section and write BENCHMARKS.md.

Usage: python benchmarks/run.py [--out BENCHMARKS.md] [--only oracle,synth,...]

With ``--only``, an existing ``--out`` file keeps every other section as it was: only the
sections that ran are replaced (matched by their ``## `` headings).
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib
import os
import sys
import time
from pathlib import Path

# one BLAS thread, as in the pipeline's workers; set before numpy is imported anywhere
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # `benchmarks` is not installed; run from any folder

SECTIONS = [
    "oracle", "check_labels", "physics", "short_protocol", "coacd", "physics_warp",
    "physics_builtin", "negatives_physics", "synth",
    "render", "pipeline", "label", "reader", "train", "durability", "curate",
]


def _load() -> str:
    """Other work on this shared machine inflates every figure: record how busy it was."""
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=ROOT / "BENCHMARKS.md")
    parser.add_argument("--only", default=",".join(SECTIONS), help="comma-separated sections")
    args = parser.parse_args(argv)
    from benchmarks.common import machine

    wanted = [s for s in args.only.split(",") if s]
    unknown = sorted(set(wanted) - set(SECTIONS))
    if unknown:
        parser.error(f"unknown sections {unknown}; known: {SECTIONS}")
    lines = [
        "# Benchmarks",
        "",
        "Written by `make bench` (`python benchmarks/run.py --out BENCHMARKS.md`); each section",
        "below names what it ran. Medians over repeated runs; the machines are shared and noisy,",
        "so compare ratios measured side by side in one run rather than absolute times.",
        "",
        f"- date: {dt.date.today().isoformat()}",
        f"- machine: {machine()}",
        f"- load average at start (1, 5, 15 min): {_load()}",
        "",
    ]
    start = _load()
    sections: list[list[str]] = []
    for name in wanted:
        t0 = time.perf_counter()
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        section = importlib.import_module(f"benchmarks.bench_{name}").run()
        sections.append(section)
        lines += section
        print(f"bench: {name} done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    at = next(i for i, line in enumerate(lines) if line.startswith("- load average at start"))
    lines.insert(at + 1, f"- load average at end: {_load()}")
    if set(wanted) != set(SECTIONS) and args.out.exists():
        # a partial run replaces only its own sections: the others keep what they measured
        note = (f"(This section was re-run on its own with `python benchmarks/run.py --only "
                f"{args.only}` on {dt.date.today().isoformat()}, load average {start} at the "
                f"start and {_load()} at the end.)")
        text = merge_sections(args.out.read_text(), sections, note)
    else:
        text = "\n".join(lines) + "\n"
    args.out.write_text(text)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


def _blocks(text: str) -> tuple[list[str], list[list[str]]]:
    """A benchmarks file split into its header and its ``## `` sections (each a list of lines,
    the heading first)."""
    head: list[str] = []
    blocks: list[list[str]] = []
    for line in text.splitlines():
        if line.startswith("## "):
            blocks.append([line])
        elif blocks:
            blocks[-1].append(line)
        else:
            head.append(line)
    return head, blocks


def merge_sections(old: str, sections: list[list[str]], note: str = "") -> str:
    """``old`` (a BENCHMARKS.md) with the ``## `` sections of each new section's lines in
    place of the old sections of the same headings; sections whose headings are new are
    appended. ``note``, when given, follows each new heading (when and how it was re-run).
    Everything else in ``old`` is kept as it is."""
    head, blocks = _blocks(old)
    for lines in sections:
        _, new = _blocks("\n".join(lines))
        if note:
            new = [[b[0], "", note, *b[1:]] for b in new]
        new = [b if b[-1] == "" else [*b, ""] for b in new]  # a blank line before the next
        titles = {b[0] for b in new}
        at = [i for i, b in enumerate(blocks) if b[0] in titles]
        keep = [b for b in blocks if b[0] not in titles]
        pos = at[0] if at else len(blocks)
        pos -= sum(1 for i in at if i < pos)
        blocks = keep[:pos] + new + keep[pos:]
    out = head + [line for b in blocks for line in b]
    return "\n".join(out).rstrip("\n") + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
