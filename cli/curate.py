"""`acbins select`, `acbins split`, `acbins merge`: new stores made from stores, with lineage.

The work is :mod:`acbins.curate`'s (on the engine through :mod:`acbins.pipeline.curate`); this
parses and prints. Exit status 0: the store was made; 2: refused (a filter that keeps nothing,
a malformed glob, stores that cannot be merged, an output that exists, a disk that refuses
writes); nothing is written then."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from acbins.cli.console import (
    DEFAULT_NP,
    DEFAULT_NY,
    NpOption,
    NyOption,
    choice_option,
    console,
    count,
)
from acbins.curate.split import SplitBy

Workers = Annotated[
    int | None,
    typer.Option(
        help="Local Dask worker processes for the per-object work (rewriting filtered "
        "objects' views); default: this process."
    ),
]
Scheduler = Annotated[
    str | None, typer.Option(help="Run on an existing Dask cluster, e.g. tcp://host:8786.")
]
Json = Annotated[bool, typer.Option("--json", help="Print the summary as JSON on stdout.")]


def _report(s, json_: bool) -> None:
    from acbins.cli.console import console

    step = s.step
    if json_:
        typer.echo(
            json.dumps(
                {
                    "store": str(s.path),
                    "objects": s.objects,
                    "linked": s.linked,
                    "copied": s.copied,
                    "rewritten": s.rewritten,
                    "seconds": s.seconds,
                    "notes": s.notes,
                    "lineage_step": step.model_dump(mode="json") if step else None,
                },
                indent=2,
            )
        )
        return
    b, a = step.counts_before, step.counts_after
    console.print(
        f"{s.path}: {step.operation}: {count(a.objects, 'object')} ({a.done} done, "
        f"{a.views_with_points} views with points) from {b.objects} ({b.done} done, "
        f"{b.views_with_points} views with points); {s.linked} shard files linked, "
        f"{s.copied} copied, {s.rewritten} objects rewritten, in {s.seconds:.1f} s",
        highlight=False,
        soft_wrap=True,
    )
    for note in s.notes:
        console.print(f"  {note}", highlight=False, soft_wrap=True, markup=False)


def _success_range(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        lo, hi = (float(x) for x in text.split(","))
    except ValueError:
        raise typer.BadParameter(
            f"expected LO,HI (fractions), got {text!r}", param_hint="--success"
        ) from None
    return lo, hi


def select(
    store: Annotated[Path, typer.Argument(help="The store to select from.")],
    out: Annotated[Path, typer.Option("--out", help="The new store (must not exist).")],
    id_: Annotated[
        list[str] | None,
        typer.Option("--id", help="Object id or glob (e.g. 'Mug_*'); repeat for several."),
    ] = None,
    category: Annotated[
        list[str] | None, typer.Option("--category", help="Category; repeat for several.")
    ] = None,
    split: Annotated[str | None, typer.Option(help="Only objects of this split.")] = None,
    exclude_failed: Annotated[
        bool, typer.Option("--exclude-failed", help="Leave out objects whose render failed.")
    ] = False,
    min_points: Annotated[
        int | None, typer.Option(help="Keep views with at least this many points.")
    ] = None,
    min_bins: Annotated[
        int | None,
        typer.Option(
            help="Keep views whose successful grasps fall in at least this many bins of the "
            "labelled resolution --ny/--np."
        ),
    ] = None,
    ny: NyOption = DEFAULT_NY,
    np_: NpOption = DEFAULT_NP,
    success: Annotated[
        str | None,
        typer.Option(
            help="LO,HI: keep objects whose fraction of successful grasps is in [LO, HI]."
        ),
    ] = None,
    judges: Annotated[
        str | None,
        typer.Option(
            help="A,B: two or more quality names of the source's grasp files (e.g. "
            "flex,mujoco, acbins relabel's judge beside FleX's), read from the store's source "
            "folder; use with --disagree."
        ),
    ] = None,
    disagree: Annotated[
        str | None,
        typer.Option(
            help="exclude: keep only the grasps on which the --judges agree; keep: only those "
            "on which they disagree. Each object's grasps are re-selected from the kept ones."
        ),
    ] = None,
    workers: Workers = None,
    scheduler: Scheduler = None,
    json_: Json = False,
) -> None:
    """A new store holding a subset of STORE's objects, views and grasps; shard files are
    hard-linked (copied across file systems), views dropped by a view filter are emptied
    (points cleared, n_points 0) and grasps dropped by a grasp filter re-selected from the kept
    ones, in a rewrite of only that object's shards. Labels are kept. STORE's lock is held
    while it is read."""
    from acbins.cli.console import bin_spec_option
    from acbins.curate.operations import SelectFilters, select_store
    from acbins.pipeline.curate import curate_mapper

    filters = SelectFilters(
        ids=list(id_ or []),
        categories=list(category or []),
        split=split,
        exclude_failed=exclude_failed,
        min_points=min_points,
        min_bins=min_bins,
        bins=bin_spec_option(ny, np_) if min_bins is not None else None,
        success=_success_range(success),
        judges=tuple(judges.split(",")) if judges is not None else None,
        disagree=disagree,
    )
    with curate_mapper(workers, scheduler) as mapper:
        s = select_store(store, out, filters, mapper=mapper)
    _report(s, json_)


def split(
    store: Annotated[Path, typer.Argument(help="The store to split.")],
    test: Annotated[float, typer.Option(help="Fraction of objects held out for testing.")] = 0.2,
    by: Annotated[
        SplitBy,
        choice_option(SplitBy, "--by", "object, or category (whole categories held out: "
                      "unseen categories)."),
    ] = SplitBy.object,
    seed: Annotated[int, typer.Option(help="Seed of the split (the same seed, the same split).")]
    = 0,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Write a new store; without it STORE's split is replaced."),
    ] = None,
    json_: Json = False,
) -> None:
    """A new deterministic train/test split; training and evaluation read the store's
    objects/split."""
    from acbins.curate.operations import split_store

    s = split_store(store, test=test, by=by.value, seed=seed, out=out)
    _report(s, json_)
    if not json_:
        _print_test_objects(s.path)


def _print_test_objects(path: Path) -> None:
    """Which objects went to the test split (the first 20; `acbins ls` lists them all)."""
    from rich.markup import escape

    from acbins.store import open_store

    t = open_store(path).objects
    test = [(str(i), str(c)) for i, c, sp in zip(t.id, t.category, t.split, strict=True)
            if str(sp) == "test"]
    cats = sorted({c for _, c in test})
    console.print(
        f"test split: {count(len(test), 'object')} of {len(t)}, categories "
        + escape(", ".join(cats)),
        highlight=False, soft_wrap=True,
    )
    for oid, _ in test[:20]:
        console.print("  " + escape(oid), highlight=False, soft_wrap=True)
    if len(test) > 20:
        console.print(f"  ... and {len(test) - 20} more: acbins ls {path} --split test",
                      highlight=False, soft_wrap=True)


def merge(
    stores: Annotated[list[Path], typer.Argument(help="Two or more stores made alike.")],
    out: Annotated[Path, typer.Option("--out", help="The merged store (must not exist).")],
    workers: Workers = None,
    scheduler: Scheduler = None,
    json_: Json = False,
) -> None:
    """One store from stores made with the same settings (otherwise refused, naming the
    setting); the same object (mesh digest and scale) in two inputs is kept once and
    reported; label resolutions present in every input are kept."""
    from acbins.curate.operations import merge_stores
    from acbins.pipeline.curate import curate_mapper

    with curate_mapper(workers, scheduler) as mapper:
        s = merge_stores(list(stores), out, mapper=mapper)
    _report(s, json_)
