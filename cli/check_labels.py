"""`acbins check-labels SOURCE [--json]`."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from acbins.cli.console import console, fmt_rate, progress_bar


def check_labels(
    source: Path = typer.Argument(
        ..., help="Acronym-style folder: grasps/*.h5 and meshes/<Category>/<hash>.obj."
    ),
    json_: bool = typer.Option(False, "--json", help="Print the report as JSON on stdout."),
    friction: float = typer.Option(
        1.0, help="Friction coefficient of the oracle's cone (Acronym's FleX used 1.0)."
    ),
    limit: int | None = typer.Option(None, help="Check only the first K objects."),
) -> None:
    """Relabel a folder's grasps with the oracle and print its agreement with the file labels:
    confusion matrix, accuracy, precision and recall, per object and overall.

    Exit code 1 when some object could not be checked (each is listed with the reason)."""
    from rich.table import Table

    from acbins.grasps.check import check_source

    n_files = _count(source) if limit is None else min(_count(source), limit)
    with progress_bar(disable=json_) as bar:
        task = bar.add_task("check-labels", total=n_files)
        report = check_source(
            source, friction=friction, limit=limit,
            on_object=lambda oid, ok: bar.advance(task),
        )
    if json_:
        typer.echo(json.dumps(report.as_dict(), indent=2))
    else:
        table = Table(title=f"oracle vs file labels (friction {friction:g})")
        table.add_column("object", overflow="fold")
        for col in ("tp", "fp", "fn", "tn", "accuracy", "precision", "recall"):
            table.add_column(col, justify="right")
        rows = list(report.agreement.per_object.items())
        rows.append(("overall", report.agreement.overall))
        for name, c in rows:
            table.add_row(
                name, str(c.tp), str(c.fp), str(c.fn), str(c.tn),
                fmt_rate(c.accuracy), fmt_rate(c.precision), fmt_rate(c.recall),
            )
        console.print(table)
        for oid, reason in report.failures.items():
            console.print(f"[red]failed[/red] {oid}: {reason}")
    if report.failures:
        raise typer.Exit(1)


def _count(source: Path) -> int:
    from acbins.sources.folder import list_grasp_files

    return len(list_grasp_files(source))
