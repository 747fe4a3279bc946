"""`acbins export STORE --format webdataset|parquet --out DIR [--ny --np]`: one sample per view.

The work is :func:`acbins.curate.export.export_store`'s. Exit status 0: written; 2: refused
(an unknown format or resolution, an output that exists, no done object, a disk that refuses
writes); nothing is left at DIR then."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from acbins.cli.console import choice_option, count
from acbins.cli.curate import Json, Scheduler
from acbins.curate.formats import ExportFormat


def export(
    store: Annotated[Path, typer.Argument(help="The store to export.")],
    format_: Annotated[ExportFormat, choice_option(ExportFormat, "--format",
                                                   "webdataset or parquet.")],
    out: Annotated[Path, typer.Option("--out", help="The export folder (must not exist).")],
    ny: Annotated[
        int | None, typer.Option("--ny", help="Only this resolution's labels (with --np).")
    ] = None,
    np_: Annotated[int | None, typer.Option("--np", help="Pitch bins (with --ny).")] = None,
    objects_per_shard: Annotated[
        int, typer.Option(help="Objects per tar / Parquet file.")
    ] = 10,
    include_empty: Annotated[
        bool, typer.Option("--include-empty", help="Also export views with no points.")
    ] = False,
    workers: Annotated[
        int | None, typer.Option(help="Local Dask worker processes (default: this process).")
    ] = None,
    scheduler: Scheduler = None,
    json_: Json = False,
) -> None:
    """Export every view of the done objects: points, camera pose, camera-frame grasps,
    success, labels, object id and category; WebDataset tars or Parquet files, sharded."""
    from acbins.cli.console import bin_spec_option, console
    from acbins.curate.export import export_store
    from acbins.pipeline.curate import curate_mapper

    if (ny is None) != (np_ is None):
        raise typer.BadParameter("give both --ny and --np, or neither", param_hint="--ny/--np")
    specs = None if ny is None else [bin_spec_option(ny, np_)]
    with curate_mapper(workers, scheduler, prefix="export") as mapper:
        s = export_store(
            store, out, format=format_.value, specs=specs, objects_per_shard=objects_per_shard,
            include_empty=include_empty, mapper=mapper,
        )
    if json_:
        d = {k: getattr(s, k) for k in ("format", "shards", "objects", "views", "bytes")}
        typer.echo(json.dumps(
            {"path": str(s.path), **d, "seconds": s.seconds, "patterns": s.patterns}, indent=2
        ))
        return
    console.print(
        f"{s.path}: {count(s.views, 'view')} of {count(s.objects, 'object')} in "
        f"{count(s.shards, s.format + ' shard')} "
        f"({s.bytes / 1e6:.1f} MB) in {s.seconds:.1f} s ({s.views_per_s:.0f} views/s)",
        highlight=False,
        soft_wrap=True,
    )
    for split, pattern in s.patterns.items():
        console.print(f"  {split}: {s.path / pattern}", highlight=False, soft_wrap=True)
    first = "test" if "test" in s.patterns else next(iter(s.patterns))
    console.print(
        f"read it with datasets.load_dataset({str(s.path)!r}, split={first!r})"
        + (f" or webdataset.WebDataset({str(s.path / s.patterns[first])!r})"
           if s.format == "webdataset" else "")
        + f"; its fields are in {s.path / 'README.md'}",
        highlight=False, soft_wrap=True,
    )
