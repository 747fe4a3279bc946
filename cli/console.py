"""The console, progress bar and number formats shared by the commands."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from enum import StrEnum
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from acbins.conventions import DEFAULT_RESOLUTION
from acbins.progress import Progress as ProgressCallback

console = Console(stderr=True)

# The --ny/--np options of every command that takes a bin resolution: ``ny: NyOption =
# DEFAULT_NY, np_: NpOption = DEFAULT_NP``, read once as a BinSpec by bin_spec_option.
DEFAULT_NY, DEFAULT_NP = DEFAULT_RESOLUTION
NY_HELP = "Yaw bins over [0, 2pi), 1-255 (with --np: the resolution, as labels/y{ny}p{np})."
NP_HELP = "Pitch bins over [0, pi], 1-255."
NyOption = Annotated[int, typer.Option("--ny", help=NY_HELP)]
NpOption = Annotated[int, typer.Option("--np", help=NP_HELP)]


def progress_bar(disable: bool = False, *extra_columns) -> Progress:
    """A rich progress bar on stderr: description, bar, done/total, extra columns, elapsed, ETA."""
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        *extra_columns,
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
        console=console,
        disable=disable,
    )


@contextlib.contextmanager
def progress_callback(description: str, disable: bool = False) -> Iterator[ProgressCallback | None]:
    """A rich progress bar shown while the block runs, as the library's ``progress(done, total,
    note)`` callback (:mod:`acbins.progress`): the note (a rate) in its own column. None when
    ``disable``."""
    if disable:
        yield None
        return
    bar = progress_bar(False, TextColumn("{task.fields[note]}"))
    task = bar.add_task(description, total=None, note="")
    started = False

    def tick(done: int, total: int, note: str) -> None:
        nonlocal started
        if not started:  # drawn from the first report on: an error before it draws no bar
            bar.start()
            started = True
        bar.update(task, completed=done, total=total, note=note)

    try:
        yield tick
    finally:
        if started:
            bar.stop()


def choice_option(choices: type[StrEnum], flag: str, help: str, **kwargs: Any) -> Any:
    """A ``typer.Option`` of one of the names of ``choices`` (an Enum), listed in ``--help`` as
    ``[a|b]``; anything else is refused as ``FLAG must be one of a, b, got 'x'`` (exit code 2).
    The command receives the Enum member."""
    names = [c.value for c in choices]

    def parse(value: Any) -> StrEnum:
        if isinstance(value, choices):
            return value
        try:
            return choices(value)
        except ValueError:
            raise typer.BadParameter(
                f"{flag} must be one of {', '.join(names)}, got {value!r}"
            ) from None

    return typer.Option(flag, parser=parse, metavar="[" + "|".join(names) + "]", help=help,
                        **kwargs)  # fmt: skip


def bin_spec_option(ny: int, np_: int):
    """The ``--ny/--np`` options as a :class:`acbins.bins.BinSpec`, or typer's usage error:
    the one place a command turns them into the value it passes on."""
    import typer

    from acbins.bins import BinSpec

    try:
        return BinSpec(ny, np_)
    except ValueError as e:
        raise typer.BadParameter(str(e), param_hint="--ny/--np") from None


def fmt_rate(x: float) -> str:
    """A fraction as a percentage with one decimal, or '-' when undefined."""
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f}%"


MAX_LISTED = 20  # failed objects listed by a command's summary; the rest are in its output


def print_failures(failed: list[dict[str, str]], where: str = "the output") -> None:
    """One line per failed object (``id``, ``stage``, ``error``) of a job's summary, at most
    :data:`MAX_LISTED`, then how many more there are and where they are recorded."""
    from rich.markup import escape

    for f in failed[:MAX_LISTED]:
        console.print("[red]failed[/red] " + escape(f"{f['id']} ({f['stage']}): {f['error']}"),
                      highlight=False, soft_wrap=True)
    if len(failed) > MAX_LISTED:
        console.print(f"... and {len(failed) - MAX_LISTED} more (all are in {where})",
                      highlight=False)


def count(n: int, noun: str) -> str:
    """``"1 object"``, ``"3 objects"``: a count with its noun in the right number."""
    return f"{n} {noun}{'' if n == 1 else 's'}"
