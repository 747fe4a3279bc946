"""`acbins ls STORE [--split test] [--category Mug] [--status failed] [--id ID] [--json]`."""

from __future__ import annotations

import json
from pathlib import Path

import typer


def ls(
    store: Path = typer.Argument(..., help="The acbins store (a .zarr directory)."),
    split: list[str] = typer.Option(
        [], "--split", help="Only objects of this split (train or test); repeatable."
    ),
    category: list[str] = typer.Option([], "--category", help="Only this category; repeatable."),
    status: list[str] = typer.Option(
        [], "--status", help="Only objects that are done, failed or pending; repeatable."
    ),
    ids: list[str] = typer.Option([], "--id", help="Only the object of this id; repeatable."),
    json_: bool = typer.Option(False, "--json", help="Print the rows as JSON on stdout."),
) -> None:
    """List the objects of a store: index, id, category, split, status, views that see it,
    successful grasps and label resolutions.

    Examples: `acbins ls data.zarr --split test`, `acbins ls data.zarr --status failed`,
    `acbins ls data.zarr --category Mug --json`.
    """
    from acbins.store import open_store
    from acbins.store.listing import list_objects

    try:
        rows = list_objects(
            open_store(store), split=split, category=category, status=status, ids=ids
        )
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
    if json_:
        typer.echo(json.dumps([r.as_dict() for r in rows], indent=2))
        return
    _print(store, rows)


def _print(store: Path, rows) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    con = Console()
    t = Table(title=escape(f"{store}: {len(rows)} object{'s' * (len(rows) != 1)}"))
    for col, kw in (
        ("#", {"justify": "right"}), ("id", {"overflow": "fold"}), ("category", {}),
        ("split", {}), ("status", {}), ("views seen", {"justify": "right"}),
        ("successes", {"justify": "right"}), ("labels", {}),
    ):
        t.add_column(col, **kw)
    colour = {"done": "green", "failed": "red", "pending": "yellow"}
    for r in rows:
        seen = "-" if r.views_with_points is None else f"{r.views_with_points}/{r.views}"
        ok = "-" if r.successes is None else f"{r.successes}/{r.grasps}"
        t.add_row(
            str(r.index), escape(r.id), escape(r.category), r.split,
            f"[{colour[r.status]}]{r.status}[/{colour[r.status]}]", seen, ok,
            ", ".join(r.labels) or "-",
        )
    con.print(t)
    for r in rows:
        if r.failure:
            con.print(f"[red]failed[/red] {r.index} " + escape(f"{r.id}: {r.failure}"),
                      soft_wrap=True, highlight=False)
