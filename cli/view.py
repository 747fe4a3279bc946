"""`acbins view STORE [--port 8080] [--ny 8 --np 4]`: the interactive viewer in the browser.
The work is :mod:`acbins.viz.viewer`'s; this parses, prints the URL and waits for Ctrl-C."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from acbins.cli.console import DEFAULT_NP, DEFAULT_NY, NpOption, NyOption


def view(
    store: Path = typer.Argument(..., help="The acbins store (a .zarr directory)."),
    port: int = typer.Option(8080, "--port", min=1, max=65535, help="Port to serve on."),
    host: str = typer.Option(
        "127.0.0.1", "--host", help="Address to bind (127.0.0.1: this machine only; use ssh -L)."
    ),
    ny: NyOption = DEFAULT_NY,
    np_: NpOption = DEFAULT_NP,
    object_: str | None = typer.Option(
        None, "--object", help="Object id (objects/id) or index to open first."
    ),
    view_: int = typer.Option(0, "--view", min=0, help="View to open first."),
    max_count: int = typer.Option(50, "--max-count", min=0, help="Grippers drawn at most."),
    sample: Path | None = typer.Option(
        None, "--sample", help="An `acbins sample` output (.npz) to overlay."
    ),
    cloud: Path | None = typer.Option(
        None, "--cloud", help="The cloud that sample was decoded for (else the selected view's)."
    ),
    evaluation: Path | None = typer.Option(
        None, "--evaluation",
        help="An `acbins evaluate` or `acbins pick` output folder (or report.json) to step.",
    ),
    allow_origin: list[str] = typer.Option(
        [], "--allow-origin",
        help="Also accept pages and websockets from this NAME[:PORT] (default: only "
             "localhost/127.0.0.1 with the viewer's port; e.g. a local port other than the "
             "viewer's of an ssh -L tunnel, or this machine's name with --host 0.0.0.0).",
    ),
) -> None:
    """Serve a local web viewer of STORE: pick an object and a view, see its cloud, mesh and
    grasps (by bin or success), filter by bin, success and count, see the bin grid."""
    from acbins.cli.console import bin_spec_option, console
    from acbins.errors import AcbinsError, UsageError
    from acbins.viz import scene as S
    from acbins.viz.viewer import DatasetViewer, ViewerOptions

    spec = bin_spec_option(ny, np_)
    if cloud is not None and sample is None:
        raise typer.BadParameter("--cloud is the cloud of a --sample file; give --sample too")
    opts = ViewerOptions(spec=spec, view=view_, max_count=max_count)
    if sample is not None:
        opts.sample = S.load_sample(sample)
        if cloud is not None:
            from acbins.model.sample import load_cloud

            opts.sample_cloud = load_cloud(cloud)
    if evaluation is not None:
        from acbins.evaluate.samples import open_samples

        opts.trials = S.load_trials(evaluation)
        opts.trial_samples = open_samples(evaluation)  # None: the report saved none
        opts.trial_scenes = S.open_pick_scenes(evaluation)  # an `acbins pick` report's

    def log(msg: str) -> None:
        console.print(msg, highlight=False, markup=False, soft_wrap=True)

    def mesh_lookup(i: int):
        return viewer.store.mesh(i)

    notice = None
    if object_ is not None:
        try:
            from acbins.store import open_store
            from acbins.viz.show import resolve_object

            opts.object_index = resolve_object(open_store(store), object_)
        except AcbinsError as e:
            notice = f"{e}; showing the first object instead"
    try:
        viewer = DatasetViewer(store, opts, host=host, port=port, mesh_lookup=mesh_lookup, log=log,
                               allow_origins=tuple(allow_origin))
    except OSError as e:  # the address cannot be bound at all
        raise UsageError(f"cannot serve on {host}:{port}: {e}") from None
    if notice is not None and viewer.error is None:
        viewer.report(notice)  # in the page and in the terminal
    bound = viewer.server.get_port()  # viser moves on to the next free port when one is taken
    if bound != port:
        typer.echo(f"port {port} is in use; serving on {bound}")
    typer.echo(f"acbins view: open {viewer.url}")
    if host in ("127.0.0.1", "localhost"):
        typer.echo(
            f"from another machine: ssh -N -L {bound}:127.0.0.1:{bound} THIS_HOST, "
            f"then open http://localhost:{bound}"
        )
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
