"""`acbins render SOURCE --out STORE`: render views, transform grasps, shard them to Zarr.

The work is :func:`acbins.pipeline.render.run_render`'s; this parses, shows progress and prints
the summary."""

from __future__ import annotations

import json
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from acbins.errors import AcbinsError, UsageError
from acbins.store.schema import RenderSettings

MAX_LISTED = 20
_D = RenderSettings()  # the defaults of every option below: one home, the settings type
# RenderSettings' fields as the options that set them (for one-sentence errors)
OPTIONS = {
    "views": "--views", "grasps": "--grasps", "points": "--points", "width": "--width",
    "height": "--height", "yfov_deg": "--yfov", "distance": "--distance", "seed": "--seed",
    "split_test": "--split-test", "backend": "--backend",
}


class Backend(StrEnum):
    raycast = "raycast"
    pyrender_egl = "pyrender-egl"
    pyrender_osmesa = "pyrender-osmesa"


def render(
    source: Annotated[
        Path,
        typer.Argument(
            help="Acronym-style folder: grasps/*.h5 and meshes/<Category>/<hash>.obj (real "
            "Acronym, its sample, or what `acbins synth` wrote)."
        ),
    ],
    out: Annotated[
        Path, typer.Option("--out", "-o", help="The Zarr store to write (or resume).")
    ],
    views: Annotated[int, typer.Option(help="Views per object.")] = _D.views,
    grasps: Annotated[
        int,
        typer.Option(
            help="Grasps per object: a seeded subset of the file's; an object with fewer keeps "
            "all of them, repeated to fill (grasps/source_index records each one's row)."
        ),
    ] = _D.grasps,
    points: Annotated[
        int, typer.Option(help="Points per view (farthest-point sampled; padded when fewer).")
    ] = _D.points,
    width: Annotated[int, typer.Option(help="Image width, pixels.")] = _D.width,
    height: Annotated[int, typer.Option(help="Image height, pixels.")] = _D.height,
    yfov: Annotated[float, typer.Option(help="Vertical field of view, degrees.")] = _D.yfov_deg,
    distance: Annotated[
        tuple[float, float],
        typer.Option(help="Camera distance range LO HI from the object's box centre, metres."),
    ] = _D.distance,
    seed: Annotated[
        int, typer.Option(help="Root seed: the same seed gives identical arrays.")
    ] = _D.seed,
    workers: Annotated[
        int | None,
        typer.Option(help="Local worker processes (default: the core count)."),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            help="Run on an existing Dask cluster, e.g. tcp://host:8786 (its workers must see "
            "SOURCE and STORE at the same paths). Excludes --workers."
        ),
    ] = None,
    backend: Annotated[
        Backend,
        typer.Option(help="Depth renderer: embree ray casting (fastest on CPUs) or pyrender."),
    ] = Backend(_D.backend),
    limit: Annotated[
        int | None,
        typer.Option(
            help="Compute at most K of the objects still to do in this run (the store holds "
            "all of them); run again without it to finish."
        ),
    ] = None,
    split_test: Annotated[
        float, typer.Option(help="Fraction of objects held out as the test split.")
    ] = _D.split_test,
    quality: Annotated[
        str | None,
        typer.Option(help="Which grasp quality becomes grasps/success: flex (Acronym's labels), "
                     "oracle or mujoco (acbins synth's, or added by `acbins relabel`). Default: "
                     "the one the source's files hold their labels in (flex for Acronym's). "
                     "Recorded in the store."),
    ] = None,
    overwrite: Annotated[
        bool,
        typer.Option(help="Replace a store made with other settings instead of refusing it."),
    ] = False,
    allow_outside_source: Annotated[
        bool,
        typer.Option(
            "--allow-outside-source",
            help="Read meshes that a grasp file's object/file places outside SOURCE (an "
            "absolute path, '..', a symlink out); refused by default.",
        ),
    ] = False,
    json_: Annotated[
        bool, typer.Option("--json", help="Print the summary as JSON on stdout.")
    ] = False,
    no_progress: Annotated[
        bool, typer.Option("--no-progress", help="No progress bar.")
    ] = False,
) -> None:
    """Render partial point clouds of every object, transform its grasps into every camera
    frame, and write them to a Zarr store. Re-running the same command resumes.

    Exit status 0: every object is done. 3: some objects failed (each recorded in the store
    with its stage and error; the others are written; a re-run retries them). 2: the run was
    refused (a store made with other settings, a store in use by another run, an unusable
    source, bad options).
    """
    from acbins.cli.console import progress_callback
    from acbins.errors import validation_message
    from acbins.pipeline.render import run_render

    if workers is not None and scheduler:
        raise UsageError("give --workers or --scheduler, not both")
    settings = dict(
        views=views, grasps=grasps, points=points, width=width, height=height,
        yfov_deg=yfov, distance=distance, seed=seed, backend=backend.value,
        split_test=split_test, quality=quality,
    )
    try:
        with progress_callback("render", disable=json_ or no_progress) as tick:
            summary = run_render(
                source, out, settings, workers=workers, scheduler=scheduler, limit=limit,
                overwrite=overwrite, progress=tick, allow_outside_source=allow_outside_source,
            )
    except ValueError as exc:
        if isinstance(exc, AcbinsError):
            raise
        # a bad option is one sentence naming it, not pydantic's report with its links
        raise UsageError(validation_message(exc, OPTIONS)) from None
    if json_:
        typer.echo(json.dumps(summary.as_dict(), indent=2))
    else:
        _print(summary)
    raise typer.Exit(summary.exit_code)


def _print(summary) -> None:
    from rich.markup import escape
    from rich.table import Table

    from acbins.cli.console import console

    s = summary
    table = Table(title=f"acbins render -> {s.store}")
    # the rate is of the compute phase only; the start-up (cluster, plan, store) is apart
    compute = s.timings.get("compute", 0.0)
    for col in ("objects", "done", "failed", "skipped", "pending", "start-up s", "compute s",
                "views/s (compute)", "total s"):
        table.add_column(col, justify="right")
    table.add_row(
        str(s.objects), str(s.done), str(len(s.failed)), str(s.skipped), str(s.pending),
        f"{max(s.seconds - compute, 0.0):.1f}", f"{compute:.1f}", f"{s.views_per_s:.0f}",
        f"{s.seconds:.1f}",
    )
    console.print(table)
    if s.splits:
        console.print(
            ", ".join(f"{n} {sp}" for sp, n in s.splits.items())
            + f" objects (which: acbins ls {s.store} --split test)",
            highlight=False, soft_wrap=True,
        )
    for w in s.warnings:
        console.print(f"[yellow]warning:[/yellow] {escape(w)}", highlight=False, soft_wrap=True)
    for r in s.redone:
        console.print(
            f"[yellow]redone[/yellow] {r.index} {r.id}: was done but broken ({r.error})",
            highlight=False, soft_wrap=True,
        )
    if s.failed:
        failed = Table(title=f"{len(s.failed)} failed", title_style="red")
        failed.add_column("index", justify="right")
        failed.add_column("object", overflow="fold")
        failed.add_column("stage")
        failed.add_column("error", overflow="fold")
        for f in s.failed[:MAX_LISTED]:
            failed.add_row(str(f.index), f.id, f.stage, f.error)
        console.print(failed)
        if len(s.failed) > MAX_LISTED:
            console.print(f"... and {len(s.failed) - MAX_LISTED} more (all are in the store)")
    if s.pending:
        console.print(f"{s.pending} objects left for a later run (--limit): run again to resume")
    elif s.done + s.skipped:
        console.print(
            f"next: acbins label {s.store} --ny 8 --np 4   (then acbins stats / view / train)",
            highlight=False, soft_wrap=True,
        )
