"""`acbins label STORE --ny 8 --np 4`: label every camera-frame grasp with its approach bin.

The work is :func:`acbins.pipeline.label.run_label`'s; this parses and prints the summary."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from acbins.cli.console import DEFAULT_NP, DEFAULT_NY, NpOption, NyOption, count
from acbins.errors import UsageError


def label(
    store: Annotated[Path, typer.Argument(help="A store written by `acbins render`.")],
    ny: NyOption = DEFAULT_NY,
    np_: NpOption = DEFAULT_NP,
    overwrite: Annotated[
        bool, typer.Option(help="Delete and redo this resolution's labels if it exists.")
    ] = False,
    workers: Annotated[
        int | None,
        typer.Option(
            help="Parallel workers (default: the core count): threads in this process, "
            "spawned processes from 1,000 objects on."
        ),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(help="Run on an existing Dask cluster, e.g. tcp://host:8786."),
    ] = None,
    cluster: Annotated[
        bool,
        typer.Option(
            help="Start a local Dask cluster of --workers processes instead of threads (worth "
            "its ~4 s start only for very large stores)."
        ),
    ] = False,
    json_: Annotated[
        bool, typer.Option("--json", help="Print the summary as JSON on stdout.")
    ] = False,
    no_progress: Annotated[bool, typer.Option("--no-progress", help="No progress bar.")] = False,
) -> None:
    """Label every camera-frame grasp of every view with its [c_pitch, c_yaw] bin into
    labels/y{ny}p{np}. Several resolutions live side by side; re-running one that is complete
    does nothing unless --overwrite.

    Exit status 0: every rendered object is labelled. 3: some objects failed (recorded in the
    store). 2: refused (bad bin counts, not an acbins store, objects not rendered yet, store
    in use).
    """
    from acbins.cli.console import bin_spec_option, console, progress_callback
    from acbins.pipeline.label import run_label

    if workers is not None and scheduler:
        raise UsageError("give --workers or --scheduler, not both")
    spec = bin_spec_option(ny, np_)
    with progress_callback(f"label {spec.name}", disable=json_ or no_progress) as tick:
        s = run_label(
            store, spec, overwrite=overwrite, workers=workers, scheduler=scheduler,
            engine="cluster" if cluster else "auto", progress=tick,
        )
    if json_:
        typer.echo(json.dumps(s.as_dict(), indent=2))
    else:
        if s.labelled == 0 and not s.failed:
            console.print(f"labels/{s.spec}: all {s.skipped} rendered objects already labelled")
        else:
            console.print(
                f"labels/{s.spec}: {count(s.labelled, 'object')} labelled ({s.labels:,} grasps, "
                f"{s.labels_per_s / 1e6:.1f} M labels/s, {s.engine} x {s.workers or '?'}), "
                f"{s.skipped} already done, {s.not_rendered} not rendered (failed)",
                highlight=False,
            )
        for f in s.failed:
            console.print(f"[red]failed[/red] {f.index} {f.id}: {f.error}", highlight=False)
        console.print(
            f"next: acbins stats {store} --ny {spec.ny} --np {spec.np}; acbins view {store}; "
            f"acbins train {store} --model gonet --ny {spec.ny} --np {spec.np} --out RUN",
            highlight=False, soft_wrap=True,
        )
    raise typer.Exit(s.exit_code)
