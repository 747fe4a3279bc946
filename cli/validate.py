"""`acbins validate STORE [--sample 8] [--all-views] [--schemas DIR]`.

Exit codes: 0 valid; 1 defects found, each one printed (a path that is no acbins store at all is
one such defect); 2 the store is of a newer major format version (refused, not checked).
"""

from __future__ import annotations

from pathlib import Path

import typer


def validate(
    store: Path = typer.Argument(..., help="The acbins store (a .zarr directory)."),
    sample: int = typer.Option(
        8, "--sample", min=1, help="Views per object whose grasps are checked against the poses."
    ),
    all_views: bool = typer.Option(False, "--all-views", help="Check every view, not a sample."),
    seed: int = typer.Option(0, "--seed", help="Seed of the view sample."),
    schemas: Path | None = typer.Option(
        None, "--schemas", help="Also check this schemas/ folder against the code's models."
    ),
    no_meshes: bool = typer.Option(
        False, "--no-meshes",
        help="Skip loading the source's meshes (which checks that no camera is inside one).",
    ),
) -> None:
    """Check a store against its schema and against itself; name every defect."""
    from acbins.errors import EXIT_INCOMPLETE, UsageError
    from acbins.store.errors import StoreVersionError
    from acbins.store.validate import check_schemas
    from acbins.store.validate import validate as run_validate

    try:
        defects = run_validate(
            store, sample=None if all_views else sample, seed=seed, meshes=not no_meshes
        )
    except StoreVersionError as e:
        raise UsageError(f"refused: {e}") from None
    if schemas is not None:
        defects += check_schemas(schemas)
    if not defects:
        typer.echo(f"{store}: valid")
        for note in _state_notes(store):
            typer.echo(f"  note: {note}")
        return
    typer.echo(f"{store}: {len(defects)} defect{'s' * (len(defects) != 1)}")
    for d in defects:
        typer.echo(f"  {d}")
    raise typer.Exit(EXIT_INCOMPLETE)


def _state_notes(store: Path) -> list[str]:
    """What a valid store still lacks, in words: failed or pending objects, no labels. Valid
    means the arrays agree with the schema and each other, not that the data are complete."""
    from acbins.store import open_store

    st = open_store(store)
    done = st.done
    failed = sum(1 for i in st.failures if not done[i])
    pending = int((~done).sum()) - failed
    notes = []
    if failed:
        notes.append(f"{failed} object{'s' * (failed != 1)} failed (their reasons: acbins ls "
                     f"{store} --status failed; a re-run of render retries them)")
    if pending:
        notes.append(f"{pending} object{'s' * (pending != 1)} not rendered yet (run render "
                     "again to finish)")
    if not st.label_specs():
        notes.append(f"no labels yet (acbins label {store} --ny 8 --np 4)")
    return notes
