"""`acbins synth`: write an Acronym-style folder of built-in (or the user's) objects with
oracle-labelled grasps. The work is :func:`acbins.synth.build.synth_folder`'s; this parses,
shows progress and prints the summary."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from acbins.cli.console import choice_option, count
from acbins.grasps.judges import JudgeName


def synth(
    out: Annotated[
        Path,
        typer.Argument(
            help="Folder to write: OUT/grasps/<Category>_<hash>_<scale>.h5 and "
            "OUT/meshes/<Category>/<hash>.obj, read by the pipeline exactly like Acronym.",
            file_okay=False,
        ),
    ],
    objects: Annotated[
        int,
        typer.Option(
            "--objects", "-n", min=1,
            help="Number of built-in objects (cycling through 14 categories: Mug, Bottle, Box, "
            "Can, Ball, Bowl, Banana, Capsule, Cone, Donut, LBlock, TBlock, Rock, Blob). "
            "Ignored with --meshes.",
        ),
    ] = 20,
    seed: Annotated[
        int,
        typer.Option(
            "--seed", min=0,
            help="Root seed: the same seed gives byte-identical files.",
        ),
    ] = 0,
    meshes: Annotated[
        Path | None,
        typer.Option(
            "--meshes",
            help="Use your own meshes instead (obj, stl, ply, glb, gltf, off; searched "
            "recursively). Category: the parent folder's name, or the file stem for files "
            "directly in the folder. A mesh that fails to load is reported; the rest go on.",
            exists=True, file_okay=False, dir_okay=True,
        ),
    ] = None,
    scale: Annotated[
        float,
        typer.Option(
            "--scale",
            help="Factor from your meshes' units to metres (0.001 for millimetres); stored as "
            "Acronym's object/scale. Built-in objects are in metres, scale 1.0.",
        ),
    ] = 1.0,
    grasps: Annotated[
        int,
        typer.Option(
            "--grasps", min=1,
            help="Grasps per object (Acronym has 2000), each labelled by the oracle.",
        ),
    ] = 2000,
    judge: Annotated[
        JudgeName,
        choice_option(JudgeName, "--judge", "Who labels the grasps: oracle (geometric, fast) "
                      "or physics (MuJoCo shake test; concave meshes are decomposed once, "
                      "minutes each)."),
    ] = JudgeName.oracle,
    overwrite: Annotated[
        bool,
        typer.Option(
            "--overwrite",
            help="Replace OUT/grasps and OUT/meshes if they already hold files (nothing else "
            "in OUT is touched). Without it such an OUT is refused.",
        ),
    ] = False,
) -> None:
    """Write an Acronym-style folder of objects with oracle-labelled grasps (2000 each).

    Exit status 0: every object was written. 1: some objects failed (listed; the rest are
    written). 2: a usage error, e.g. OUT already holds grasps and --overwrite was not given.
    """
    import numpy as np
    from rich.table import Table

    from acbins.cli.console import console, fmt_rate, progress_bar
    from acbins.errors import EXIT_INCOMPLETE
    from acbins.synth.build import Failure, synth_folder

    with progress_bar() as bar:
        task = bar.add_task("synth", total=None)

        def advance(done: int, total: int, item) -> None:
            name = item.object if isinstance(item, Failure) else item.id
            bar.update(task, completed=done, total=total, description=f"synth {name[:40]}")

        report = synth_folder(
            out, objects=objects, seed=seed, meshes=meshes, scale=scale, grasps=grasps,
            overwrite=overwrite, progress=advance, judge=judge.value,
        )

    table = Table(title=f"acbins synth -> {out}")
    # ids and paths are what a user copies: fold long ones, never cut them
    table.add_column("object", overflow="fold")
    table.add_column("category")
    table.add_column("grasps", justify="right")
    table.add_column("success", justify="right")
    table.add_column("seconds", justify="right")
    for o in report.objects:
        table.add_row(
            o.id, o.category, str(o.n_grasps), fmt_rate(o.success_fraction), f"{o.seconds:.2f}"
        )
    console.print(table)
    if report.objects:
        f = report.success_fractions
        seconds = sum(o.seconds for o in report.objects) / len(report.objects)
        console.print(
            f"{count(len(report.objects), 'object')} written; success fraction median "
            f"{float(np.median(f)):.1%} (min {f.min():.1%}, max {f.max():.1%}); "
            f"{seconds:.2f} s per object",
            highlight=False,
        )
        console.print(f"next: acbins render {out} --out {out}.zarr", highlight=False,
                      soft_wrap=True)
    if report.failures:
        failed = Table(title=f"{len(report.failures)} failed", title_style="red")
        failed.add_column("object", overflow="fold")
        failed.add_column("error", overflow="fold")
        for f_ in report.failures:
            failed.add_row(f_.object, f_.error)
        console.print(failed)
        raise typer.Exit(EXIT_INCOMPLETE)
