"""`acbins relabel SOURCE --out DIR --judge physics`: new labels beside FleX's, in a new folder.

The work is :func:`acbins.pipeline.relabel.run_relabel`'s; this parses and prints."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from acbins.cli.console import choice_option, count
from acbins.errors import UsageError
from acbins.grasps.judges import JudgeName


def relabel(
    source: Annotated[Path, typer.Argument(help="Acronym-style folder (only read).")],
    out: Annotated[
        Path, typer.Option("--out", "-o", help="The Acronym-style folder to write (or resume).")
    ],
    judge: Annotated[
        JudgeName,
        choice_option(JudgeName, "--judge", "physics (MuJoCo shake test, quality 'mujoco') or "
                      "oracle."),
    ] = JudgeName.physics,
    workers: Annotated[
        int | None, typer.Option(help="Local worker processes (default: the core count).")
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(help="Run on an existing Dask cluster, e.g. tcp://host:8786 (its workers "
                     "must see SOURCE and DIR at the same paths). Excludes --workers."),
    ] = None,
    limit: Annotated[
        int | None, typer.Option(help="Relabel at most K of the objects still to do.")
    ] = None,
    max_grasps: Annotated[
        int | None,
        typer.Option(help="Judge only each file's first K grasps (the others get reason 5, "
                     "never success)."),
    ] = None,
    cache_dir: Annotated[
        Path | None,
        typer.Option(help="Where convex decompositions are cached (default "
                     "~/.cache/acbins/coacd, or $ACBINS_CACHE/coacd)."),
    ] = None,
    overwrite: Annotated[
        bool, typer.Option(help="Start again in a DIR made with other settings.")
    ] = False,
    json_: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Judge every grasp of SOURCE again and write an Acronym-style folder whose grasp files
    keep FleX's labels untouched and hold the new ones under grasps/qualities/<judge's name>/;
    meshes are linked, not copied. Re-running the same command resumes.

    Exit status 0: every object is done. 3: some failed (recorded in DIR/.acbins-relabel/failed
    with stage and error; a re-run retries them). 2: refused."""
    from acbins.cli.console import console, print_failures
    from acbins.pipeline.relabel import run_relabel

    if workers is not None and scheduler:
        raise UsageError("give --workers or --scheduler, not both")
    summary = run_relabel(source, out, judge=judge.value, workers=workers, scheduler=scheduler,
                          limit=limit, max_grasps=max_grasps, cache_dir=cache_dir,
                          overwrite=overwrite)
    if json_:
        typer.echo(json.dumps(summary.as_dict(), indent=2))
    else:
        s = summary
        console.print(f"relabel -> {s.store}: {count(s.objects, 'object')}, {s.done} done, "
                      f"{len(s.failed)} failed, {s.skipped} skipped, {s.pending} pending; "
                      f"{s.grasps} grasps, {s.successes} successes, {s.seconds:.1f} s")
        print_failures(s.failed, "its state folder")
    raise typer.Exit(summary.exit_code)
