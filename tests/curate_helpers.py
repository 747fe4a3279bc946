"""Checks shared by the curation tests: a derived store is valid, a refused command wrote
nothing."""

from __future__ import annotations

from pathlib import Path

from acbins.store.validate import validate


def assert_valid(path: Path) -> None:
    """``acbins validate`` finds no defect in the store at ``path`` (every view sampled)."""
    defects = validate(path, sample=None)
    assert defects == [], [str(d) for d in defects]


def assert_nothing_written(out: Path) -> None:
    """Neither ``out`` nor a half-built ``.out.*`` beside it exists."""
    assert not out.exists()
    assert not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]
