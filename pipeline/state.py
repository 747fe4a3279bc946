"""The per-object JSON records that the resumable jobs outside a store (`relabel`, `pick`) keep
in their output's state folder: written whole or not at all, and fsynced before they appear,
since a resumed run trusts them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from acbins.store.records import atomic_write


def _default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON-serialisable: {type(x).__name__}")


def write_json(path: str | Path, data: Any) -> None:
    """``data`` as JSON at ``path`` (numpy scalars and arrays as numbers and lists)."""
    atomic_write(Path(path), json.dumps(data, indent=1, sort_keys=True, default=_default).encode())
