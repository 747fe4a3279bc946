"""Write docs/cli.md, the command reference, from the CLI itself (typer's click commands).

    .venv/bin/python scripts/cli_reference.py            # rewrite docs/cli.md
    .venv/bin/python scripts/cli_reference.py --check    # exit 1 if docs/cli.md is stale

Commands come in workflow order (WORKFLOW below); a command the list does not know yet is
appended at the end, so a new command shows up without editing this file.
"""

from __future__ import annotations

import argparse
import inspect
import sys
from pathlib import Path

import typer

from acbins.cli.app import app

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "cli.md"

# (heading, commands) in the order a user meets them
WORKFLOW = [
    ("Make or check a source folder", ["synth", "check-labels", "relabel"]),
    ("Make a store", ["render", "label"]),
    ("Look at a store", ["ls", "stats", "validate", "show", "view"]),
    ("Curate and export", ["select", "split", "merge", "export"]),
    ("Learn and evaluate", ["train", "sample", "evaluate", "pick"]),
]


# typer 0.29 vendors its own click (typer._click): parameters are read through what they
# print in --help (get_help_record), not through click's classes.
def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def command_section(name: str, cmd: typer.core.TyperCommand) -> list[str]:
    """A markdown section for one command: its usage line, its help, a table of its
    arguments and options as ``acbins NAME --help`` prints them."""
    ctx = typer.Context(cmd, info_name=f"acbins {name}")
    args = [p for p in cmd.params if p.param_type_name == "argument"]
    usage = " ".join(["[OPTIONS]", *(p.name.upper() + ("..." if p.nargs == -1 else "")
                                      for p in args)])  # fmt: skip
    lines = [f"### `acbins {name}`", "", f"`acbins {name} {usage}`", ""]
    doc = inspect.cleandoc(cmd.help or "").replace("\b\n", "")
    if doc:
        lines += [doc, ""]
    rows = []
    for p in cmd.params:
        if p.hidden:
            continue
        record = p.get_help_record(ctx)
        if record is None:
            continue
        decl, text = record
        if p.param_type_name == "argument":
            decl = p.name.upper() + decl[len(p.name) :]
        rows.append((decl, text))
    if rows:
        lines += ["| argument / option | what |", "|---|---|"]
        lines += [f"| `{_cell(d)}` | {_cell(h)} |" for d, h in rows]
        lines.append("")
    return lines


def render() -> str:
    group = typer.main.get_command(app)
    commands = dict(group.commands)
    out = [
        "# The CLI: every command, in workflow order",
        "",
        "Reference, generated from the commands themselves by `python scripts/cli_reference.py`",
        "(do not edit by hand; `--check` says whether this page is current). `acbins CMD --help`",
        "prints the same. Exit codes (`acbins.errors`): 0 done; 1 the command ran and lists what",
        "it could not do (synth, check-labels, validate); 2 refused (bad options, a store made",
        "with other settings, a store in use, a file that cannot be read: the message names",
        "it); 3 a pipeline run in which some objects failed (recorded; the others are done);",
        "130 interrupted (Ctrl-C).",
        "",
    ]
    for heading, names in WORKFLOW:
        present = [n for n in names if n in commands]
        if not present:
            continue
        out += [f"## {heading}", ""]
        for n in present:
            out += command_section(n, commands.pop(n))
    if commands:
        out += ["## Other commands", ""]
        for n in sorted(commands):
            out += command_section(n, commands[n])
    return "\n".join(out).rstrip() + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if docs/cli.md is stale")
    args = ap.parse_args()
    text = render()
    if args.check:
        current = OUT.read_text() if OUT.is_file() else ""
        if current != text:
            print(f"{OUT.relative_to(ROOT)} is stale: run python scripts/cli_reference.py")
            return 1
        return 0
    OUT.write_text(text)
    print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
