"""`acbins sample`: decode grasps of a trained GoNet / GraspNet for a point cloud. The work is
:mod:`acbins.model.sample`'s; this parses and prints a summary."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def sample(
    run: Annotated[Path, typer.Argument(help="A training run folder (or a .pt checkpoint).")],
    out: Annotated[Path, typer.Option("--out", help="Output .npz.")],
    cloud: Annotated[
        Path | None,
        typer.Option(
            "--cloud",
            exists=True,
            dir_okay=False,
            help="Point cloud in the camera frame (OpenCV axes, metres): .npy, .npz or .ply.",
        ),
    ] = None,
    store: Annotated[
        Path | None,
        typer.Option("--store", help="Take the cloud from this store's view instead of --cloud "
                     "(with --object and --view; gravity then follows the object's -z)."),
    ] = None,
    object_: Annotated[
        str | None, typer.Option("--object", help="The store's object: its id or index.")
    ] = None,
    view: Annotated[int, typer.Option("--view", min=0, help="The object's view.")] = 0,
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
    quaternion w,x,y,z), asked and reached bins, in_bin and scores to OUT.

    Examples: `acbins sample RUN --cloud view.npy --out g.npz`;
    `acbins sample RUN --store data.zarr --object 3 --view 7 --bins topdown --out g.npz`.
    """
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

    if (cloud is None) == (store is None):
        raise typer.BadParameter("give --cloud FILE or --store STORE --object ID, one of them")
    if store is None:
        points = load_cloud(cloud)
        source = str(cloud)
    else:
        if object_ is None:
            raise typer.BadParameter("--store needs --object (an id or an index)")
        points, store_gravity, source = _store_cloud(store, object_, view)
        if gravity is None:
            gravity = ",".join(repr(float(x)) for x in store_gravity)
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
        + f"; cloud {source} -> {out}",
        highlight=False,
    )


def _store_cloud(store: Path, object_: str, view: int):
    """The valid points ``(n, 3)`` of ``view`` of the object (id or index) of ``store``, the
    object's gravity (-z) in that camera's frame, and a description of where they came from."""
    from acbins.errors import AcbinsError
    from acbins.evaluate.methods import gravity_in_camera
    from acbins.store import open_store

    st = open_store(store)
    try:
        i = int(object_) if object_.isdigit() else st.objects.index(object_)
        v = st.view(i, view)  # refuses an index or view out of range, or an object not done
    except KeyError:
        raise typer.BadParameter(f"{store} has no object {object_!r} (acbins ls lists them)",
                                 param_hint="--object") from None
    except AcbinsError as e:
        raise typer.BadParameter(str(e), param_hint="--object/--view") from None
    n = int(v.n_points)
    if n == 0:
        raise typer.BadParameter(f"view {view} of object {i} has no points", param_hint="--view")
    return (v.points[:n].astype(float), gravity_in_camera(v.camera_pose),
            f"{store} object {i} ({st.objects.id[i]}) view {view}")
