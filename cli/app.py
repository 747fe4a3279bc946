"""The `acbins` typer app. Each command lives in its own module and stays thin: it parses,
calls the library or the pipeline, and prints. Heavy imports happen inside the commands so that
`acbins --help` is instant."""

from __future__ import annotations

import sys

import typer

from acbins import __version__
from acbins.cli.check_labels import check_labels
from acbins.cli.console import console
from acbins.cli.curate import merge, select, split
from acbins.cli.evaluate import evaluate
from acbins.cli.export import export
from acbins.cli.label import label
from acbins.cli.ls import ls
from acbins.cli.relabel import relabel
from acbins.cli.render import render
from acbins.cli.sample import sample
from acbins.cli.show import show
from acbins.cli.stats import stats
from acbins.cli.synth import synth
from acbins.cli.train import train
from acbins.cli.validate import validate
from acbins.cli.view import view
from acbins.errors import AcbinsError, validation_message

app = typer.Typer(
    name="acbins",
    help="Datasets, models and evaluation for approach-constrained grasp learning (GoNet).\n\n"
    "A first run on an Acronym folder (grasps/*.h5 beside meshes/):\n\n"
    "  acbins render ACRONYM --out data.zarr\n\n"
    "  acbins label data.zarr --ny 8 --np 4\n\n"
    "  acbins stats data.zarr; acbins ls data.zarr; acbins view data.zarr\n\n"
    "  acbins train data.zarr --model gonet --out runs/gonet\n\n"
    "Each command's --help has its options and examples.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_show_locals=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"acbins {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """acbins: render, label, shard, train and evaluate approach-constrained grasp datasets."""


# in the order of the work: make or read a source, render and label it, check it, look at it,
# curate it, train, sample and evaluate
app.command("synth")(synth)
app.command("render")(render)
app.command("label")(label)
app.command("relabel")(relabel)
app.command("check-labels")(check_labels)
app.command("validate")(validate)
app.command("stats")(stats)
app.command("ls")(ls)
app.command("show")(show)
app.command("view")(view)
app.command("select")(select)
app.command("split")(split)
app.command("merge")(merge)
app.command("export")(export)
app.command("train")(train)
app.command("sample")(sample)
app.command("evaluate")(evaluate)


def main() -> None:
    """Console-script entry point: acbins' own errors (a bad file, a refused store) print as one
    line naming the file and what is wrong, with exit code 2, instead of a traceback."""
    try:
        app()
    except AcbinsError as err:
        console.print(f"[red]error:[/red] {err}", highlight=False)
        sys.exit(2)
    except ValueError as err:  # a pydantic ValidationError of a bad value: one sentence
        if not callable(getattr(err, "errors", None)):
            raise
        console.print(f"[red]error:[/red] {validation_message(err)}", highlight=False)
        sys.exit(2)
