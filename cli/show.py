"""`acbins show STORE --object ID --view K [--ny 8 --np 4] --out FILE.png`."""

from __future__ import annotations

from pathlib import Path

import typer


def show(
    store: Path = typer.Argument(..., help="The acbins store (a .zarr directory)."),
    object_: str = typer.Option(..., "--object", help="Object id (objects/id) or index."),
    view: int = typer.Option(0, "--view", min=0, help="View index of that object."),
    ny: int = typer.Option(8, "--ny", help="Yaw bins to colour the grasps by."),
    np_: int = typer.Option(4, "--np", help="Pitch bins to colour the grasps by."),
    out: Path = typer.Option(..., "--out", help="PNG file to write."),
    max_grasps: int = typer.Option(40, "--max-grasps", min=0, help="Grippers drawn at most."),
    failed: bool = typer.Option(False, "--failed", help="Also draw failed grasps, in grey."),
    seed: int = typer.Option(0, "--seed", help="Seed of the drawn subset of grasps."),
) -> None:
    """Draw one view: its point cloud, its grasps coloured by bin, and the bins' sphere."""
    from acbins.cli.console import bin_spec_option
    from acbins.errors import AcbinsError
    from acbins.store import open_store
    from acbins.viz.show import resolve_object, show_view

    spec = bin_spec_option(ny, np_)
    try:
        out = picture_path(out, store)
        st = open_store(store)
        index = resolve_object(st, object_)
        show_view(st, index, view, spec, out, max_grasps=max_grasps, failed=failed, seed=seed)
    except AcbinsError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from None
    except OSError as e:  # a read-only or full folder: one sentence, not a traceback
        typer.echo(f"error: {out}: cannot write the picture ({e.strerror or e})", err=True)
        raise typer.Exit(2) from None
    typer.echo(f"wrote {out}")


def picture_path(out: Path, store: Path) -> Path:
    """The file ``show`` writes for ``--out``: a name without a suffix gets ``.png`` (as
    matplotlib would add), an existing folder or a path inside the store is refused."""
    from acbins.outputs import OutputError, refuse_overlap

    if out.is_dir():
        raise OutputError(out, "is a folder; give the picture's file name, e.g. view.png")
    if not out.suffix:
        out = out.with_name(out.name + ".png")
    refuse_overlap(out, [store], what="picture")
    return out
