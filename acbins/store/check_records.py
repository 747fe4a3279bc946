"""Checks of the object table and of the done and failure records (:mod:`acbins.store.validate`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import BaseModel

from acbins.seeds import object_seed
from acbins.store import layout, records
from acbins.store.defects import (
    Defect,
    _listed,
)


# --- objects and records -----------------------------------------------------------------------
def _objects_defects(table: dict[str, np.ndarray], root_seed: int) -> list[Defect]:
    out = []
    ids = table.get("objects/id")
    if ids is not None:
        empty = np.flatnonzero(ids == "")
        if empty.size:
            out.append(Defect("objects/id", f"empty id at index {_listed(empty)}"))
        uniq, counts = np.unique(ids[ids != ""], return_counts=True)
        if (counts > 1).any():
            out.append(Defect("objects/id", f"ids appear more than once: {uniq[counts > 1][:5]}"))
    split = table.get("objects/split")
    if split is not None:
        bad = np.flatnonzero(~np.isin(split.astype(object), list(layout.SPLITS)))
        if bad.size:
            out.append(
                Defect("objects/split", f"not one of {layout.SPLITS} at index {_listed(bad)}")
            )
    scale = table.get("objects/scale")
    if scale is not None:
        bad = np.flatnonzero(~(np.isfinite(scale) & (scale > 0)))
        if bad.size:
            out.append(Defect("objects/scale", f"not a positive number at index {_listed(bad)}"))
    seed = table.get(layout.OBJECT_SEED)
    if seed is not None and ids is not None:
        want = np.array([object_seed(root_seed, str(i)) for i in ids], dtype=np.int64)
        bad = np.flatnonzero(np.asarray(seed) != want)
        if bad.size:
            out.append(
                Defect(
                    layout.OBJECT_SEED,
                    f"not the seed derived from the root seed and the id at index {_listed(bad)}",
                )
            )
    return out


def _record_defects(
    path: Path,
    kind: str,
    model: type[BaseModel],
    n_objects: int,
    ids: np.ndarray | None,
    spec: str | None = None,
) -> tuple[list[int], list[Defect]]:
    """Valid record indices of ``kind`` (``spec``), and the defects of the invalid ones."""
    stage = None if kind == layout.FAILURES else ("write" if spec is None else "label")
    good, out = [], []
    for i in records.indices(path, kind, spec):
        key = layout.record_key(kind, i, spec)
        if i >= n_objects:
            out.append(Defect(key, f"record for object {i}, but the store has {n_objects}", i))
            continue
        rec = records.get(path, key, model)
        if rec is None:
            out.append(Defect(key, f"record of object {i} is unreadable or invalid", i))
            continue
        problems = []
        if rec.index != i:
            problems.append(f"says index {rec.index}")
        if ids is not None and rec.id != ids[i]:
            problems.append(f"says id {rec.id!r}, objects/id is {ids[i]!r}")
        if stage is not None and rec.stage != stage:
            problems.append(f"stage is {rec.stage!r}, expected {stage!r}")
        if getattr(rec, "spec", None) != spec:
            problems.append(f"spec is {rec.spec!r}, expected {spec!r}")
        if problems:
            out.append(Defect(key, f"record of object {i} " + "; ".join(problems), i))
            continue
        good.append(i)
    return good, out
