"""`acbins stats STORE [--ny 8 --np 4] [--json] [--plot FILE.png]`."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import typer

from acbins.cli.console import DEFAULT_NP, DEFAULT_NY, NpOption, NyOption, count


def _fmt(x: float | int | None, digits: int = 1) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{digits}f}" if isinstance(x, float) and not float(x).is_integer() else f"{x:g}"


def _print(s: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    con = Console()
    o, v, g = s["objects"], s["views"], s["grasps"]
    c = s["counts"]
    con.print(
        f"[bold]{s['store']}[/bold]  format {s['format_version']}  "
        f"{count(c['objects'], 'object')} x {count(c['views'], 'view')}, {c['grasps']} grasps, "
        f"{c['points']} points"
    )
    t = Table(title="objects", show_header=True)
    for col in ("", "total", "done", "failed", "pending"):
        t.add_column(col, justify="right")
    t.add_row("all", *(str(o[k]) for k in ("total", "done", "failed", "pending")))
    for name, sp in o["splits"].items():
        t.add_row(name, str(sp["total"]), str(sp["done"]), "", "")
    con.print(t)
    for f in o["failures"]:
        # one line each, never truncated: the id and the reason are what a user acts on
        con.print(
            "[red]failed[/red] "
            + escape(
                f"{f['index']} {f['id']}: {f['stage']}: "
                + (f"{f['error_type']}: " if f["error_type"] else "")
                + f["message"]
            ),
            soft_wrap=True,
            markup=True,
            highlight=False,
        )
    for b in s.get("broken", []):
        # done, but its data are not what its record says: stats leaves it out of the numbers
        con.print(
            "[yellow]warning[/yellow] "
            + escape(
                f"object {b['index']} {b['id']} is done but broken: {b['problem']}; its data "
                "are left out of these numbers (`acbins validate` checks it, a re-run of "
                "`acbins render` redoes it)"
            ),
            soft_wrap=True,
            markup=True,
            highlight=False,
        )
    p = v["points"]
    frac = v["empty_fraction"]
    con.print(
        f"views (done objects): {v['total']}, with no points: {v['empty']}"
        + (f" ({100 * frac:.1f}%)" if frac is not None else "")
        + f"; points per view min {_fmt(p['min'])}, median {_fmt(p['median'])}, "
        f"max {_fmt(p['max'])}"
    )
    sf = g["success_fraction"]
    con.print(
        f"grasps (done objects): {g['total']}, successful {g['successful']}"
        + (f" ({100 * sf:.1f}%)" if sf is not None else "")
    )
    con.print(f"label resolutions in the store: {', '.join(s['label_specs']) or 'none'}")
    _print_lineage(con, s.get("lineage") or [])
    b = s.get("bins")
    if b is None:
        return
    if not b["labelled"]:
        con.print(
            f"[yellow]labels {b['spec']} are not in the store[/yellow] "
            f"(run `acbins label STORE --ny {b['ny']} --np {b['np']}`)"
        )
        return
    t = Table(title=f"{b['spec']}: successful grasps per bin ({b['objects']} labelled objects)")
    t.add_column("pitch \\ yaw", justify="right")
    for cy in range(b["ny"]):
        t.add_column(f"{cy * 360 / b['ny']:.0f}°", justify="right")
    for cp, row in enumerate(b["successful_per_bin"]):
        lo, hi = cp * 180 / b["np"], (cp + 1) * 180 / b["np"]
        t.add_row(f"{lo:.0f}-{hi:.0f}°", *(str(x) if x else "[red]0[/red]" for x in row))
    con.print(t)
    bpv = b["bins_per_view"]
    con.print(
        f"empty bins: {b['n_empty_bins']} of {b['ny'] * b['np']}; bins with successful grasps "
        f"per view (views with points): min {_fmt(bpv['min'])}, median {_fmt(bpv['median'])}, "
        f"mean {_fmt(bpv['mean'])}, max {_fmt(bpv['max'])}"
    )


def _print_lineage(con, steps: list[dict[str, Any]]) -> None:
    """The steps that made a derived store, oldest first: operation, options, parents, counts."""
    from rich.markup import escape

    if not steps:
        return
    con.print(f"lineage ({len(steps)} step{'s' * (len(steps) != 1)}):")
    for k, st in enumerate(steps):
        b, a = st["counts_before"], st["counts_after"]
        opts = ", ".join(f"{key}={val!r}" for key, val in st["options"].items()) or "-"
        con.print(
            escape(
                f"  {k}. {st['operation']} ({opts}) at {st['time']}, acbins "
                f"{st['code_version']}: objects {b['objects']} -> {a['objects']}, done "
                f"{b['done']} -> {a['done']}, views with points {b['views_with_points']} -> "
                f"{a['views_with_points']}"
            ),
            soft_wrap=True,
            highlight=False,
        )
        for p in st["parents"]:
            con.print(
                escape(f"     from {p['path']} (sha256 {p['sha256'][:16]}..., format "
                       f"{p['format_version']}, {p['counts']['objects']} objects)"),
                soft_wrap=True,
                highlight=False,
            )
        for note in st["notes"]:
            con.print(escape(f"     {note}"), soft_wrap=True, highlight=False)


def stats(
    store: Path = typer.Argument(..., help="The acbins store (a .zarr directory)."),
    ny: NyOption = DEFAULT_NY,
    np_: NpOption = DEFAULT_NP,
    json_: bool = typer.Option(False, "--json", help="Print the statistics as JSON."),
    plot: Path | None = typer.Option(
        None, "--plot", help="Write the per-bin heatmap and histograms to this PNG."
    ),
    quick: bool = typer.Option(
        False, "--quick", help="Check shard files by size only, not by crc32c (no full read)."
    ),
) -> None:
    """Objects, views, grasps and per-bin counts of a store: what to check before training."""
    from acbins.cli.console import bin_spec_option
    from acbins.errors import PathError
    from acbins.store import open_store
    from acbins.store.stats import compute_stats

    spec = bin_spec_option(ny, np_)
    s = compute_stats(open_store(store), spec, deep=not quick)
    if plot is not None:
        from acbins.viz.plots import plot_stats

        try:
            plot_stats(s, plot)
        except OSError as e:  # a read-only or full folder: one sentence, not a traceback
            raise PathError(plot, f"cannot write the plot ({e.strerror or e})") from None
    if json_:
        typer.echo(json.dumps(s, indent=2))
    else:
        _print(s)
        if plot is not None:
            typer.echo(f"plot written to {plot}")
