"""Checks of one object's data: its shards, digests, poses and points
(:mod:`acbins.store.validate`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import zarr

from acbins import conventions, se3
from acbins.store import layout
from acbins.store.defects import (
    CORE,
    QUAT_NORM_TOL,
    RIGID_TOL,
    ROTATION_TOL,
    SINCE,
    TRANSLATION_TOL,
    Defect,
    _count,
    _listed,
)
from acbins.store.errors import StoreError
from acbins.store.integrity import check_files, data_digest, read_rows
from acbins.store.schema import (
    DoneRecord,
)


# --- per-object data ---------------------------------------------------------------------------
def _shard_exists(path: Path, arr: zarr.Array, spec: layout.ArraySpec, index: int) -> bool:
    coords = (index,) + (0,) * (len(spec.shape) - 1)  # the object's shard along axis 0
    return (path / spec.name / arr.metadata.encode_chunk_key(coords)).is_file()


def _approach7(grasps7: np.ndarray) -> np.ndarray:
    """Approach vectors (..., 3): third column of the rotation of 7-vectors (t, wxyz)."""
    return se3.matrix_from_quat(grasps7[..., 3:7])[..., :, conventions.APPROACH_AXIS]






def _object_defects(
    path: Path,
    i: int,
    label: str,
    arrays: dict[str, zarr.Array],
    specs: dict[str, layout.ArraySpec],
    record: DoneRecord | None,
    n_views: int,
    n_points_max: int,
    sample: int | None,
    rng: np.random.Generator,
) -> tuple[list[Defect], np.ndarray | None]:
    """Defects of done object ``i``'s data (``label`` is how to name it), and its
    ``views/grasps`` block (V, G, 7), which the label checks reuse (None: unreadable)."""
    out: list[Defect] = []
    rows = {n: s.rows(i, n_views) for n, s in specs.items()}
    exists = {n: _shard_exists(path, arrays[n], specs[n], i) for n in specs}

    def where(name: str) -> str:
        return f"{name}, object {label}"

    problem = None if record is None else check_files(path, record, deep=True)
    if problem is not None:
        out.append(Defect(where("files"), f"{problem}: changed or lost after the write", i))
    for name in ("grasps/pose", "views/camera_pose", "views/grasps"):
        if not exists[name]:
            out.append(Defect(where(name), "done, but its shard is missing (no data written)", i))
    try:
        d = {n: read_rows(arrays[n], path, n, rows[n]) for n in specs}
    except StoreError as e:  # a chunk that fails its checksum, a truncated shard
        return [*out, Defect(f"data, object {label}", e.reason, i)], None
    d = {n: (v[0] if specs[n].per == "object" else v) for n, v in d.items()}
    n = d["views/n_points"]
    if exists["views/points"] and not exists["views/n_points"]:
        out.append(Defect(where("views/n_points"), "shard is missing but views/points has data", i))
    if exists["views/n_points"] and (n > 0).any() and not exists["views/points"]:
        out.append(
            Defect(where("views/points"), "shard is missing but n_points says views have points", i)
        )
    hashed = [d[k] for k in CORE]
    for name in SINCE:
        if name in d and exists[name]:  # written by the writer, so part of its hash
            hashed.append(d[name])
            bad = int((d[name] < 0).sum())
            out += _count(where(name), "negative (only the fill, -1, may be)", bad, d[name].size, i)
    if record is not None and data_digest(hashed) != record.sha256:
        out.append(
            Defect(
                where("data"),
                "differ from what the writer recorded in its done-record (sha256): changed "
                "or lost after the write",
                i,
            )
        )

    for name in ("grasps/pose", "views/camera_pose", "views/points", "views/grasps"):
        bad = int((~np.isfinite(d[name])).sum())
        out += _count(where(name), "holds NaN or inf", bad, d[name].size, i)
    bad_n = (n < 0) | (n > n_points_max)
    out += _count(
        where("views/n_points"), f"outside [0, {n_points_max}]", int(bad_n.sum()), n.size, i
    )

    pts = d["views/points"]
    valid = np.arange(pts.shape[1])[None, :] < np.clip(n, 0, n_points_max)[:, None]
    z = pts[..., 2]
    behind = valid & np.isfinite(z) & (z <= 0)
    out += _count(
        where("views/points"),
        "valid points at or behind the camera (z <= 0)",
        int(behind.sum()),
        int(valid.sum()),
        i,
    )

    pose, cam, g7 = d["grasps/pose"], d["views/camera_pose"], d["views/grasps"]
    bad_pose = se3.rigidity_error(pose) > RIGID_TOL
    out += _count(where("grasps/pose"), "not rigid transforms", int(bad_pose.sum()), len(pose), i)
    bad_cam = se3.rigidity_error(cam) > RIGID_TOL
    out += _count(
        where("views/camera_pose"), "not rigid transforms", int(bad_cam.sum()), len(cam), i
    )
    q = g7[..., 3:7].astype(np.float64)
    qn = np.linalg.norm(q, axis=-1)
    bad_q = ~(np.abs(qn - 1) <= QUAT_NORM_TOL)
    out += _count(
        where("views/grasps"), "quaternions not of unit length", int(bad_q.sum()), bad_q.size, i
    )
    neg_w = (q[..., 0] < -1e-6) & ~bad_q
    out += _count(
        where("views/grasps"),
        "quaternions with w < 0 (convention: w >= 0)",
        int(neg_w.sum()),
        neg_w.size,
        i,
    )

    # views/grasps == pose_to_7(inv(camera_pose) @ grasps/pose), on a sample of views
    views = (
        np.arange(n_views)
        if sample is None
        else np.sort(rng.choice(n_views, size=min(sample, n_views), replace=False))
    )
    views = views[~bad_cam[views]]
    if views.size and not bad_pose.all():
        gi = np.flatnonzero(~bad_pose)
        want = se3.inverse(cam[views].astype(np.float64))[:, None] @ pose[gi].astype(np.float64)
        got = g7[views][:, gi].astype(np.float64)
        okq = ~bad_q[views][:, gi] & np.isfinite(got).all(axis=-1)
        t_err = np.abs(got[..., :3] - want[..., :3, 3]).max(axis=-1)
        R = se3.matrix_from_quat(np.where(okq[..., None], got[..., 3:7], [1.0, 0, 0, 0]))
        r_err = np.abs(R - want[..., :3, :3]).max(axis=(-1, -2))
        wrong = okq & ((t_err > TRANSLATION_TOL) | (r_err > ROTATION_TOL))
        if wrong.any():
            out.append(
                Defect(
                    where("views/grasps"),
                    "inconsistent with grasps/pose and views/camera_pose "
                    f"(inv(camera_pose) @ pose): {int(wrong.sum())} of {wrong.size} sampled "
                    f"grasps in views {_listed(views)}; max error "
                    f"{t_err[okq].max():.3g} m, {r_err[okq].max():.3g} in rotation",
                    i,
                )
            )
    return out, g7
