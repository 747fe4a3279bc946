"""`acbins check-labels SOURCE [--judge oracle|physics] [--json]`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from acbins.cli.console import choice_option, console, fmt_rate, progress_bar
from acbins.grasps.judges import JudgeName


def check_labels(
    source: list[Path] = typer.Argument(
        ..., help="Acronym-style folder(s): grasps/*.h5 and meshes/<Category>/<hash>.obj; "
        "several are checked together (one row per object, one overall row)."
    ),
    json_: bool = typer.Option(False, "--json", help="Print the report as JSON on stdout."),
    friction: float = typer.Option(
        1.0, help="Friction coefficient of the oracle's cone (Acronym's FleX used 1.0)."
    ),
    limit: int | None = typer.Option(None, help="Check only the first K objects."),
    judge: Annotated[JudgeName, choice_option(
        JudgeName, "--judge", "oracle (geometric checks, fast) or physics (MuJoCo shake test)."
    )] = JudgeName.oracle,
    max_grasps: int | None = typer.Option(None, help="Check only each file's first K grasps."),
) -> None:
    """Relabel a folder's grasps with a judge and print its agreement with the file labels:
    confusion matrix, accuracy, balanced accuracy, Cohen's kappa, precision and recall, per
    object and overall; for the physics judge also how its motion measures rank against the
    file's FleX measures (Spearman).

    Exit code 1 when some object could not be checked (each is listed with the reason)."""
    from rich.table import Table

    from acbins.errors import EXIT_INCOMPLETE
    from acbins.grasps.check import check_source

    n_total = sum(_count(s) for s in source)
    n_files = n_total if limit is None else min(n_total, limit)
    with progress_bar(disable=json_) as bar:
        task = bar.add_task("check-labels", total=n_files)
        report = check_source(
            source, friction=friction, limit=limit, judge=judge.value, max_grasps=max_grasps,
            on_object=lambda oid, ok: bar.advance(task),
        )
    if json_:
        typer.echo(json.dumps(report.as_dict(), indent=2))
    else:
        title = (f"oracle vs file labels (friction {friction:g})" if judge == "oracle"
                 else "physics (MuJoCo shake test) vs file labels")
        table = Table(title=title)
        table.add_column("object", overflow="fold")
        for col in ("tp", "fp", "fn", "tn", "accuracy", "balanced", "kappa", "precision",
                    "recall"):
            table.add_column(col, justify="right")
        rows = list(report.agreement.per_object.items())
        rows.append(("overall", report.agreement.overall))
        for name, c in rows:
            table.add_row(
                name, str(c.tp), str(c.fp), str(c.fn), str(c.tn),
                fmt_rate(c.accuracy), fmt_rate(c.balanced_accuracy), _num(c.kappa),
                fmt_rate(c.precision), fmt_rate(c.recall),
            )
        console.print(table)
        if report.judge == "physics" and report.oracle:
            console.print(_summary(report))
        if report.motion:
            motion = Table(title="motion measures vs FleX's (Spearman rank correlation)")
            for col in ("measure", "spearman", "n", "ours median", "flex median"):
                motion.add_column(col, justify="right" if col != "measure" else "left")
            for name, m in report.motion.items():
                motion.add_row(name, _num(m["spearman"]), str(m["n"]),
                               _num(m["ours_median"]), _num(m["flex_median"]))
            console.print(motion)
        if report.cost:
            c = report.cost
            console.print(
                f"{c['grasps']} grasps, {c['steps_per_grasp']} steps in the full protocol, "
                f"{c.get('mean_steps_run', float('nan')):.0f} simulated on average (early "
                f"exits, re-runs), {c.get('cpu_ms_per_grasp', float('nan')):.2f} ms CPU a grasp; "
                f"{c.get('reruns', 0)} re-run at a smaller step; reasons {report.reasons}")
        for oid, reason in report.failures.items():
            console.print(f"[red]failed[/red] {oid}: {reason}")
    if report.failures:
        raise typer.Exit(EXIT_INCOMPLETE)


def _summary(report):
    """The per-object table: the physics judge against the file's labels, the oracle beside
    it, and the grasps left out as unknown."""
    from rich.table import Table

    t = Table(title="physics judge vs file labels, per object (unknown: left out, not failures)")
    for col in ("object", "physics BA", "kappa", "recall on file successes", "specificity",
                "oracle BA", "unknown"):
        t.add_column(col, justify="left" if col == "object" else "right", overflow="fold")
    for name, c in report.agreement.per_object.items():
        o = report.oracle.get(name)
        t.add_row(name, _num(c.balanced_accuracy), _num(c.kappa), _num(c.recall),
                  _num(c.specificity), _num(o.balanced_accuracy) if o else "-",
                  str(report.unknown.get(name, 0)))
    return t


def _num(x: float | None) -> str:
    """A number with 3 decimals, or '-' when undefined."""
    return "-" if x is None or x != x else f"{x:.3f}"


def _count(source: Path) -> int:
    from acbins.sources.folder import list_grasp_files

    return len(list_grasp_files(source))
