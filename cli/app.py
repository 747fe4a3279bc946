"""The `acbins` typer app. Each command lives in its own module and stays thin: it parses,
calls the library or the pipeline, and prints. Heavy imports happen inside the commands so that
`acbins --help` is instant.

One error policy for every command (:class:`Commands`): acbins' own errors
(:class:`acbins.errors.AcbinsError`: a bad file, a refused store, options that do not go
together), the system's (``OSError``: a full disk, a folder not allowed) and pydantic's
validation errors of a bad value print as one ``error:`` line, with exit code
:data:`acbins.errors.EXIT_USAGE`, instead of a traceback; the commands raise them and never
print them. Exit codes live in :mod:`acbins.errors`."""

from __future__ import annotations

from typing import NoReturn

import typer
from rich.markup import escape
from typer.core import TyperGroup

from acbins import __version__
from acbins.cli.check_labels import check_labels
from acbins.cli.console import console
from acbins.cli.curate import merge, select, split
from acbins.cli.evaluate import evaluate
from acbins.cli.export import export
from acbins.cli.label import label
from acbins.cli.ls import ls
from acbins.cli.pick import pick
from acbins.cli.relabel import relabel
from acbins.cli.render import render
from acbins.cli.sample import sample
from acbins.cli.show import show
from acbins.cli.stats import stats
from acbins.cli.synth import synth
from acbins.cli.train import train
from acbins.cli.validate import validate
from acbins.cli.view import view
from acbins.errors import EXIT_USAGE, AcbinsError, validation_message


def fail(message: str) -> NoReturn:
    """Print ``error: message`` once, on stderr, and exit with :data:`EXIT_USAGE`."""
    console.print(f"[red]error:[/red] {escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(EXIT_USAGE)


class Commands(TyperGroup):
    """acbins' commands, under the one error policy of the module docstring."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except AcbinsError as err:
            fail(str(err))
        except OSError as err:  # a full disk, a folder not allowed: the path and the reason
            fail(str(err))
        except ValueError as err:  # a pydantic ValidationError of a bad value: one sentence
            if not callable(getattr(err, "errors", None)):
                raise
            fail(validation_message(err))


app = typer.Typer(
    cls=Commands,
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
app.command("pick")(pick)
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
    """Console-script entry point (errors: :class:`Commands`)."""
    app()
