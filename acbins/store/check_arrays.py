"""Checks of a store's root attributes and of each array's structure: shape, dtype, chunks, codecs
(:mod:`acbins.store.validate`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import zarr

from acbins import conventions
from acbins.store import layout
from acbins.store.defects import (
    Defect,
    _zopen,
)
from acbins.store.schema import (
    CHECKSUM_SINCE,
    IntrinsicsModel,
    RootAttrs,
)


# --- the root ----------------------------------------------------------------------------------
def _root_defects(attrs: RootAttrs) -> list[Defect]:
    out = []
    ours = conventions.record()
    have = attrs.conventions
    for key in sorted(set(ours) | set(have)):
        if key not in have:
            out.append(Defect("root conventions", f"{key!r} is missing (this code: {ours[key]!r})"))
        elif key not in ours:
            out.append(Defect("root conventions", f"unknown entry {key!r} = {have[key]!r}"))
        elif have[key] != ours[key]:
            out.append(
                Defect(
                    "root conventions",
                    f"{key!r} is {have[key]!r}, this code uses {ours[key]!r}",
                )
            )
    want = IntrinsicsModel.from_settings(attrs.settings).model_dump()
    got = attrs.intrinsics.model_dump()
    for key, w in want.items():
        if not math.isclose(float(got[key]), float(w), rel_tol=1e-9, abs_tol=1e-9):
            out.append(
                Defect(
                    "root intrinsics",
                    f"{key} is {got[key]}, but the settings (width, height, yfov_deg) give {w}",
                )
            )
    return out


# --- array structure ---------------------------------------------------------------------------
def _dtype_ok(arr: zarr.Array, want: object) -> bool:
    if want is str:
        return arr.dtype.kind == "T"  # zarr's variable-length UTF-8 (numpy StringDType)
    return np.dtype(arr.dtype) == np.dtype(want)


def _checksummed(path: Path, name: str) -> bool:
    """Whether every chunk of array ``name`` ends in a crc32c (format 1.3's codec chain)."""
    import json

    try:
        codecs = json.loads((path / name / "zarr.json").read_bytes())["codecs"]
        inner = codecs[0]["configuration"]["codecs"] if len(codecs) == 1 else codecs
        return inner[-1]["name"] == "crc32c"
    except (OSError, ValueError, KeyError, IndexError, TypeError):
        return False


def _structure(
    path: Path, spec: layout.ArraySpec, version: tuple[int, int] | None = None
) -> tuple[zarr.Array | None, list[Defect]]:
    arr = _zopen(path, spec.name)
    if arr is None:
        return None, [Defect(spec.name, "array is missing or unreadable")]
    out = []
    unchecked = []  # a defect, but the data can still be checked
    if version is not None and version >= CHECKSUM_SINCE and not _checksummed(path, spec.name):
        v = ".".join(map(str, CHECKSUM_SINCE))
        unchecked.append(
            Defect(spec.name, f"chunks carry no crc32c checksum (format {v} requires it)")
        )
    if tuple(arr.shape) != spec.shape:
        out.append(Defect(spec.name, f"shape is {tuple(arr.shape)}, expected {spec.shape}"))
    if not _dtype_ok(arr, spec.dtype):
        want = "str (variable-length UTF-8)" if spec.dtype is str else np.dtype(spec.dtype)
        out.append(Defect(spec.name, f"dtype is {arr.dtype}, expected {want}"))
    shards = None if arr.shards is None else tuple(arr.shards)
    if shards != spec.shards:
        out.append(
            Defect(spec.name, f"shards are {shards}, expected {spec.shards} (one object a shard)")
        )
    fill = arr.fill_value
    fill = fill.item() if isinstance(fill, np.generic) else fill
    if not out and fill != spec.fill_value:
        out.append(Defect(spec.name, f"fill value is {fill!r}, expected {spec.fill_value!r}"))
    dims = tuple(arr.metadata.dimension_names or ())
    if dims != spec.dimension_names:
        out.append(
            Defect(spec.name, f"dimension names are {dims}, expected {spec.dimension_names}")
        )
    return (None if out else arr), out + unchecked
