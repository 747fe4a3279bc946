"""Reading the ``.npz`` files acbins writes (sample outputs, evaluation samples): no pickles,
the arrays a reader needs present, and an error naming the file when it is not one."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from acbins.errors import SourceError


def read_npz(path: str | Path, keys: Sequence[str], what: str) -> dict[str, np.ndarray]:
    """The arrays ``keys`` of the ``.npz`` at ``path`` (loaded, the file closed).
    :class:`SourceError` naming the file when it cannot be read, holds pickled objects, or
    lacks one of ``keys`` (``what`` says what it should have been, e.g. "an acbins sample
    output")."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in keys if k not in z]
            if missing:
                raise SourceError(path, f"not {what}: no {', '.join(missing)}")
            return {k: z[k] for k in keys}
    except SourceError:
        raise
    except (OSError, ValueError) as e:
        raise SourceError(path, f"cannot read it as {what}: {e}") from None
