"""Checks of the label arrays: their records, their specs and the labels themselves
(:mod:`acbins.store.validate`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import zarr

from acbins.bins import MAX_BINS_PER_AXIS, BinSpec
from acbins.store import layout
from acbins.store.check_data import _approach7, _shard_exists
from acbins.store.defects import (
    EDGE_TOL,
    POLE_TOL,
    Defect,
    _count,
)
from acbins.store.errors import StoreError
from acbins.store.integrity import data_digest, read_rows
from acbins.store.schema import (
    DoneRecord,
    LabelSpec,
)


def _labels_defects(
    path: Path,
    i: int,
    label: str,
    spec: BinSpec,
    arr: zarr.Array,
    aspec: layout.ArraySpec,
    record: DoneRecord | None,
    g7: np.ndarray | None,
    n_views: int,
) -> list[Defect]:
    where = f"{aspec.name}, object {label}"
    if not _shard_exists(path, arr, aspec, i):
        return [Defect(where, "labels done, but their shard is missing (no labels written)", i)]
    try:
        lab = read_rows(arr, path, aspec.name, aspec.rows(i, n_views))
    except StoreError as e:
        return [Defect(where, e.reason, i)]
    out: list[Defect] = []
    if record is not None and data_digest([lab]) != record.sha256:
        out.append(Defect(where, "differ from what the labeller recorded (sha256)", i))
    unwritten = (lab == layout.LABEL_FILL).any(axis=-1)
    out += _count(
        where, "unwritten labels (fill value 255)", int(unwritten.sum()), unwritten.size, i
    )
    bad = ~unwritten & ((lab[..., 0] >= spec.np) | (lab[..., 1] >= spec.ny))
    out += _count(
        where,
        f"labels out of range (c_pitch < {spec.np}, c_yaw < {spec.ny})",
        int(bad.sum()),
        bad.size,
        i,
    )
    if g7 is not None:
        wrong = label_mismatches(lab, g7, spec) & ~unwritten & ~bad
        out += _count(
            where, "labels differ from the bins of views/grasps", int(wrong.sum()), wrong.size, i
        )
    return out


def _label_spec_defects(name: str, arr: zarr.Array) -> tuple[BinSpec | None, list[Defect]]:
    """The resolution stored under ``labels/{name}`` and what is wrong with its record (the
    resolution is None where the name is not one)."""
    where = f"labels/{name}"
    try:
        bins = BinSpec.parse(name)  # the store's spelling of a resolution: labels/y8p4
    except ValueError as e:
        return None, [Defect(where, str(e))]
    ny, np_ = bins.ny, bins.np
    if not (ny <= MAX_BINS_PER_AXIS and np_ <= MAX_BINS_PER_AXIS):
        return None, [Defect(where, f"more than {MAX_BINS_PER_AXIS} bins on an axis")]
    try:
        spec = LabelSpec.model_validate(dict(arr.attrs))
    except ValueError as e:
        return None, [Defect(where, f"attributes are not a label spec: {e}")]
    out = []
    if (spec.name, spec.n_yaw, spec.n_pitch) != (name, ny, np_):
        out.append(
            Defect(
                where,
                f"attributes describe {spec.name} ({spec.n_yaw} yaw, {spec.n_pitch} "
                f"pitch bins), not {name}",
            )
        )
    ours = LabelSpec.of(bins)
    for key in ("pitch", "yaw", "yaw_convention", "bin_index"):
        if getattr(spec, key) != getattr(ours, key):
            out.append(
                Defect(
                    where, f"{key} is {getattr(spec, key)!r}, this code uses {getattr(ours, key)!r}"
                )
            )
    return bins, out


def _label_names(path: Path) -> list[str]:
    d = path / "labels"
    if not d.is_dir():
        return []
    return sorted(e.name for e in d.iterdir() if (e / "zarr.json").is_file())


def label_mismatches(labels: np.ndarray, grasps7: np.ndarray, spec: BinSpec) -> np.ndarray:
    """Boolean ``(...)``: stored labels ``(..., 2)`` that differ from what :mod:`acbins.bins`
    computes from camera-frame grasps ``(..., 7)`` (t, quaternion wxyz), away from bin edges
    and poles. Grasps that are not finite unit quaternions are not judged here."""
    q = grasps7[..., 3:7].astype(np.float64)
    ok = np.isfinite(grasps7).all(axis=-1) & (np.abs(np.linalg.norm(q, axis=-1) - 1) < 0.1)
    out = np.zeros(labels.shape[:-1], dtype=bool)
    if not ok.any():
        return out
    a = _approach7(grasps7[ok].astype(np.float64))
    pitch, yaw = spec.angles(a)
    want = spec.label_angles(pitch, yaw)
    lab = labels[ok]
    fp = spec.np * pitch / math.pi
    fy = spec.ny * yaw / (2 * math.pi)
    near_p = np.abs(fp - np.round(fp)) < EDGE_TOL
    near_y = (np.abs(fy - np.round(fy)) < EDGE_TOL) | (np.sin(pitch) < POLE_TOL)
    bad = ((lab[..., 0] != want[..., 0]) & ~near_p) | ((lab[..., 1] != want[..., 1]) & ~near_y)
    out[ok] = bad
    return out
