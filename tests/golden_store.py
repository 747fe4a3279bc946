"""The golden store: a tiny store rendered and labelled with a fixed seed, recorded as decoded
arrays in ``tests/data/golden_store.npz``, and the rules that compare a fresh one against it.

Why rules and not digests: the ray cast (embree) and the point sampler take other SIMD paths on
other processors, so float32 results may differ in their last bits from one CPU to another, and a
last-bit difference can move the number of rays that hit the object or the sampler's start and
near-ties. What must hold on every machine, array by array:

* strings, integers and booleans (ids, categories, splits, mesh hashes, source indices, success,
  point counts): exactly equal;
* floats that come from arithmetic on recorded inputs (scale, object-frame grasps, camera poses,
  camera-frame grasps): within ``FLOAT_ATOL`` (1e-5: metres for translations, unitless for
  rotations and quaternions). float32 carries ~7 digits, so the values here (|x| <= 1 m) differ
  by ~1e-7 across SIMD paths; 1e-5 leaves a 100x margin and is 100x below a 1 mm error;
* labels: exactly equal, except a grasp whose recorded approach angle lies within
  ``BIN_EDGE_RAD`` (1e-5 rad) of a bin edge may fall in the neighbouring bin (a last-bit
  difference can cross an edge; nothing else can);
* points (camera frame, metres), per view: either every valid point within ``POINT_ATOL``
  (1e-5 m) of its counterpart (the same rays hit, the sampler made the same choices), or, where
  the sampler chose differently (another start or near-tie), the cloud as a set: every point on
  the recorded object's surface within ``SURFACE_TOL`` (0.1 mm: float32 ray casts at <= 1 m are
  accurate to ~1e-7 m) and the symmetric nearest-neighbour (Hausdorff) distance to the recorded
  cloud no larger than the two clouds' farthest-point spacing (``spacing_bound``) plus one
  pixel's footprint at their depth: each point of one farthest-point subset of a surface lies
  within the other subset's covering radius, which farthest-point sampling keeps below its
  smallest pairwise distance (two subsets of one view come within 1% of that bound, measured),
  and a silhouette ray that hits on one CPU and misses on another moves a point by at most a
  pixel. Padding past ``n_points`` is zero in both.

The recorded file was made by ``python tests/golden_store.py record`` (see
``tests/data/golden_store.md`` for the commit and machine).
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
import zarr
from pipeline_helpers import make_source
from scipy.spatial import cKDTree

from acbins import se3
from acbins.bins import BinSpec
from acbins.conventions import Intrinsics
from acbins.sources.acronym import load_mesh, read_grasp_file

GOLDEN = Path(__file__).parent / "data" / "golden_store.npz"
SETTINGS = dict(views=4, grasps=20, points=256, seed=7)
N_SOURCE_GRASPS = 40
LABELS = BinSpec(8, 4)
INTRINSICS = Intrinsics.from_fov()  # the render's default camera, which SETTINGS keep

FLOAT_ATOL = 1e-5
POINT_ATOL = 1e-5
SURFACE_TOL = 1e-4
BIN_EDGE_RAD = 1e-5


@dataclass(frozen=True)
class Mismatch:
    """One array that does not agree with the recorded one: which, how many elements, and the
    largest difference (in the array's units; inf where shapes or values cannot be paired)."""

    array: str
    n_elements: int
    max_diff: float
    why: str

    def __str__(self) -> str:
        return (
            f"{self.array}: {self.n_elements} element(s) differ, "
            f"largest {self.max_diff:.3g} ({self.why})"
        )


def build(root: Path, client) -> Path:
    """Render and label the golden store under ``root`` (the source folder beside it); its path."""
    from acbins.pipeline.label import run_label
    from acbins.pipeline.render import run_render

    src = make_source(root / "src", n_grasps=N_SOURCE_GRASPS)
    out = root / "store.zarr"
    summary = run_render(src, out, SETTINGS, client=client)
    if summary.done != 3:
        raise RuntimeError(f"golden render finished {summary.done} of 3 objects")
    run_label(out, LABELS.ny, LABELS.np)
    return out


def read_arrays(store: Path) -> dict[str, np.ndarray]:
    """Every array of ``store`` decoded into numpy, by path (strings as ``<U``)."""
    out: dict[str, np.ndarray] = {}

    def walk(group: zarr.Group, prefix: str) -> None:
        for name, arr in group.arrays():
            a = np.asarray(arr[...])
            if a.dtype.kind in "TO":
                a = np.array(a.tolist(), dtype=np.str_)
            out[prefix + name] = a
        for name, sub in group.groups():
            walk(sub, prefix + name + "/")

    walk(zarr.open_group(str(store), mode="r"), "")
    return out


def source_meshes(source: Path, ids: np.ndarray) -> list[trimesh.Trimesh]:
    """The scaled object-frame mesh of each object ``ids`` (store order) of the source folder
    ``source`` (rebuilt from code by :func:`build`, so the same on every machine)."""
    by_id = {}
    for f in sorted((source / "grasps").glob("*.h5")):
        g = read_grasp_file(f)
        by_id[g.id] = load_mesh(g)
    return [by_id[str(i)] for i in ids]


# --- the rules ------------------------------------------------------------------------------


def _exact(name: str, got: np.ndarray, want: np.ndarray) -> Mismatch | None:
    bad = got != want
    if not bad.any():
        return None
    if got.dtype.kind in "iub" and want.dtype.kind in "iub":
        diff = float(np.abs(got.astype(np.int64) - want.astype(np.int64)).max())
    else:
        diff = float("inf")
    return Mismatch(name, int(bad.sum()), diff, "must be equal exactly")


def _close(name: str, got: np.ndarray, want: np.ndarray, atol: float) -> Mismatch | None:
    diff = np.abs(got.astype(np.float64) - want.astype(np.float64))
    bad = ~(diff <= atol)  # NaN counts as a difference
    if not bad.any():
        return None
    return Mismatch(name, int(bad.sum()), float(np.nanmax(diff)), f"tolerance {atol:g}")


def _quaternions(name: str, got: np.ndarray, want: np.ndarray) -> Mismatch | None:
    """Camera-frame grasps ``(..., 7)``: translation within FLOAT_ATOL, the quaternion within
    FLOAT_ATOL up to its sign (q and -q are one rotation)."""
    t = np.abs(got[..., :3].astype(np.float64) - want[..., :3])
    q = np.minimum(
        np.abs(got[..., 3:].astype(np.float64) - want[..., 3:]),
        np.abs(got[..., 3:].astype(np.float64) + want[..., 3:]),
    )
    diff = np.concatenate([t, q], axis=-1)
    bad = ~(diff <= FLOAT_ATOL)
    if not bad.any():
        return None
    return Mismatch(name, int(bad.sum()), float(np.nanmax(diff)), f"tolerance {FLOAT_ATOL:g}")


def _labels(
    name: str, got: np.ndarray, want: np.ndarray, grasps7: np.ndarray, spec: BinSpec
) -> Mismatch | None:
    """Labels equal, except where the recorded approach angle lies within BIN_EDGE_RAD of a bin
    edge and the new label is the neighbouring bin."""
    bad = (got != want).any(axis=-1)
    if not bad.any():
        return None
    a = se3.approach(se3.pose_from_7(grasps7.astype(np.float64)))
    pitch, yaw = spec.angles(a)
    pitch_edge = np.abs(pitch * spec.np / np.pi - np.round(pitch * spec.np / np.pi))
    pitch_edge *= np.pi / spec.np
    yaw_steps = yaw * spec.ny / (2 * np.pi)
    yaw_edge = np.abs(yaw_steps - np.round(yaw_steps)) * 2 * np.pi / spec.ny
    step = np.abs(got.astype(np.int64) - want.astype(np.int64))
    step[..., 1] = np.minimum(step[..., 1], spec.ny - step[..., 1])  # yaw wraps at 0 / 2 pi
    near = np.stack([pitch_edge, yaw_edge], axis=-1) <= BIN_EDGE_RAD
    excused = ((step == 0) | ((step == 1) & near)).all(axis=-1)
    real = bad & ~excused
    if not real.any():
        return None
    return Mismatch(
        name, int(real.sum()), float(step[real].max()),
        f"labels must be equal except within {BIN_EDGE_RAD:g} rad of a bin edge",
    )


def spacing_bound(points: np.ndarray) -> float:
    """The smallest distance between two points of a farthest-point subset ``(M, 3)``: an upper
    bound on its covering radius over the cloud it was drawn from (metres)."""
    if len(points) < 2:
        return 0.0
    d, _ = cKDTree(points).query(points, k=2)
    return float(d[:, 1].min())


def _points(
    got: dict[str, np.ndarray], want: dict[str, np.ndarray], meshes: list[trimesh.Trimesh] | None
) -> tuple[Mismatch | None, list[str]]:
    """Compare ``views/points`` view by view; also returns which views needed the set rule."""
    pts_got, pts_want = got["views/points"], want["views/points"]
    n = want["views/n_points"]
    n_views = len(n) // len(want["objects/id"])
    bad_views: list[tuple[int, int, float, str]] = []
    as_sets: list[str] = []
    for k in range(len(n)):
        a, b = pts_got[k, : n[k]].astype(np.float64), pts_want[k, : n[k]].astype(np.float64)
        pad = np.abs(pts_got[k, n[k]:]).max(initial=0.0)
        if pad > 0:
            bad_views.append((k, int((pts_got[k, n[k]:] != 0).sum()), float(pad), "padding"))
            continue
        d = np.abs(a - b)
        if (d <= POINT_ATOL).all():
            continue
        # The sampler chose other points: compare the clouds as sets on the object's surface.
        as_sets.append(f"view {k}")
        if meshes is None:
            bad_views.append((k, int((d > POINT_ATOL).sum()), float(d.max()), "pointwise"))
            continue
        mesh = meshes[k // n_views]
        T = got["views/camera_pose"][k].astype(np.float64)
        _, off, _ = trimesh.proximity.closest_point(mesh, se3.transform_points(T, a))
        if (off > SURFACE_TOL).any():
            bad_views.append((k, int((off > SURFACE_TOL).sum()), float(off.max()),
                              f"off the object's surface by more than {SURFACE_TOL:g} m"))
            continue
        h = max(cKDTree(b).query(a)[0].max(), cKDTree(a).query(b)[0].max())
        # a silhouette ray may hit on one CPU and miss on another: one pixel's footprint more
        pixel = max(a[:, 2].max(), b[:, 2].max()) / INTRINSICS.fx
        bound = max(spacing_bound(a), spacing_bound(b)) + pixel
        if h > bound:
            bad_views.append((k, int(n[k]), float(h), f"Hausdorff above the spacing {bound:.3g} m"))
    if not bad_views:
        return None, as_sets
    n_el = sum(v[1] for v in bad_views)
    worst = max(v[2] for v in bad_views)
    which = "; ".join(f"view {k}: {why}" for k, _, _, why in bad_views)
    return Mismatch("views/points", n_el, worst, which), as_sets


def compare(
    got: dict[str, np.ndarray],
    want: dict[str, np.ndarray],
    meshes: list[trimesh.Trimesh] | None = None,
) -> tuple[list[Mismatch], list[str]]:
    """Every array of ``got`` against the recorded ``want`` by the rules of this module: the
    mismatches, and the views whose points agreed only as sets (``meshes``: the scaled meshes in
    store order, for the surface check)."""
    out: list[Mismatch] = []
    for name in sorted(set(got) ^ set(want)):
        where = "recorded" if name in want else "new"
        out.append(Mismatch(name, 0, float("inf"), f"only in the {where} store"))
    as_sets: list[str] = []
    for name in sorted(set(got) & set(want)):
        g, w = got[name], want[name]
        if g.shape != w.shape:
            out.append(Mismatch(name, max(g.size, w.size), float("inf"),
                                f"shape {g.shape}, recorded {w.shape}"))
            continue
        if name == "views/points":
            if got["views/n_points"].shape == want["views/n_points"].shape and (
                got["views/n_points"] == want["views/n_points"]
            ).all():
                m, as_sets = _points(got, want, meshes)
            else:
                m = None  # views/n_points reports it; points cannot be paired view by view
        elif name.startswith("labels/"):
            m = _labels(name, g, w, want["views/grasps"], BinSpec.parse(name.split("/")[1]))
        elif name == "views/grasps":
            m = _quaternions(name, g, w)
        elif w.dtype.kind == "f":
            m = _close(name, g, w, FLOAT_ATOL)
        else:
            m = _exact(name, g, w)
        if m is not None:
            out.append(m)
    return out, as_sets


def record(path: Path = GOLDEN) -> None:
    """Build the golden store on a 1-worker local cluster and write its arrays to ``path``."""
    from distributed import Client

    from acbins.pipeline import engine

    with tempfile.TemporaryDirectory() as tmp, engine.local_cluster(1) as cluster, Client(
        cluster
    ) as client:
        arrays = read_arrays(build(Path(tmp), client))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **{k.replace("/", "__"): v for k, v in arrays.items()})
    print(f"wrote {path}: {len(arrays)} arrays")


def load(path: Path = GOLDEN) -> dict[str, np.ndarray]:
    """The recorded arrays, by store path."""
    with np.load(path, allow_pickle=False) as z:
        return {k.replace("__", "/"): z[k] for k in z.files}


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("command", choices=["record"])
    p.add_argument("--out", type=Path, default=GOLDEN)
    args = p.parse_args()
    record(args.out)
