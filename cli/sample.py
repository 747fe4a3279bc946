"""`acbins sample`: decode grasps of a trained GoNet / GraspNet for a point cloud. The work is
:mod:`acbins.model.sample`'s; this parses and prints a summary."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def sample(
    run: Annotated[Path, typer.Argument(help="A training run folder (or a .pt checkpoint).")],
    cloud: Annotated[
        Path,
        typer.Option(
            "--cloud",
            exists=True,
            dir_okay=False,
            help="Point cloud in the camera frame (OpenCV axes, metres): .npy, .npz or .ply.",
        ),
    ],
    out: Annotated[Path, typer.Option("--out", help="Output .npz.")],
    bins: Annotated[
        str,
        typer.Option(
            "--bins",
            help="pca (bins of +v2 and -v2, half the samples each), topdown (gravity's bin), "
            "random (one random bin) or P,Y (c_pitch,c_yaw).",
        ),
    ] = "pca",
    gravity: Annotated[
        str | None,
        typer.Option("--gravity", help="Gravity X,Y,Z in the camera frame (default 0,1,0)."),
    ] = None,
    n: Annotated[int, typer.Option("--n", min=1, help="Number of grasps.")] = 200,
    evaluator: Annotated[
        Path | None, typer.Option("--evaluator", help="An evaluator run to score the grasps.")
    ] = None,
    seed: Annotated[int, typer.Option("--seed", min=0)] = 0,
    device: Annotated[str, typer.Option("--device", help="cpu or cuda.")] = "cpu",
) -> None:
    """Sample N grasps in the asked bin(s); write poses (camera frame), grasps7 (translation,
    quaternion w,x,y,z), asked and reached bins, in_bin and scores to OUT."""
    import numpy as np

    from acbins.cli.console import console
    from acbins.model.sample import (
        choose_bins,
        load_cloud,
        load_run,
        parse_gravity,
        sample_grasps,
        save_samples,
    )
    from acbins.seeds import sample_rng

    points = load_cloud(cloud)
    loaded = load_run(run, device)
    g = parse_gravity(gravity)
    asked = choose_bins(loaded.spec, points, bins, n, g, sample_rng(seed))
    ev = load_run(evaluator, device) if evaluator is not None else None
    res = sample_grasps(loaded, points, asked, ev, seed)
    save_samples(out, loaded, res)
    uniq = ", ".join(str(b) for b in np.unique(asked))
    console.print(
        f"{n} grasps from {loaded.config.kind} ({loaded.checkpoint}); asked bins {uniq} of "
        f"{loaded.spec.name}; in the asked bin: {res['in_bin'].mean():.1%}"
        + ("" if ev is None else f"; mean score {np.nanmean(res['scores']):.3f}")
        + f" -> {out}",
        highlight=False,
    )
