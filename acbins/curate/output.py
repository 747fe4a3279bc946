"""The output-path check of the curation commands (one function, so a shared output-safety
module can replace it)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from acbins.curate.errors import CurateError


def check_output(out: str | Path, inputs: Iterable[str | Path]) -> Path:
    """``out`` as an absolute path, after refusing (:class:`CurateError`) an output that exists
    (a file, a store, even an empty folder), whose parent folder is missing, or that is an
    input or lies inside one (or holds one)."""
    out = Path(out).absolute()
    if out.exists() or out.is_symlink():
        raise CurateError(f"{out}: the output exists; give a new path (nothing was written)")
    if not out.parent.is_dir():
        raise CurateError(f"{out}: its parent folder {out.parent} does not exist")
    real = out.parent.resolve() / out.name
    for p in inputs:
        src = Path(p).absolute().resolve()
        if real == src or src in real.parents or real in src.parents:
            raise CurateError(f"{out}: the output must lie outside the input {src}")
    return out
