"""Convex pieces of an object mesh for the physics judge: CoACD, once per mesh, cached on disk.

MuJoCo collides meshes as their convex hulls, so a concave object (a mug's cavity, its handle)
must be given as a set of convex pieces. CoACD (Wei et al., SIGGRAPH 2022; the ``coacd`` wheel)
cuts the mesh into pieces whose concavity is below ``threshold`` (a fraction of the mesh's
bounding-box diagonal). That costs seconds to minutes per object, so the pieces are cached by
the sha256 of the mesh's vertices and faces (float64/int64 bytes, object frame, after scaling)
together with the parameters: the same mesh at the same settings is decomposed once.

The geometric criterion (why the defaults are what they are)
-----------------------------------------------------------
A piece that stands proud of the mesh moves the surface the fingers touch: a thin part (a toy
table's 2 mm plate, a mug's wall) thickened by a few millimetres is another object to grasp,
and the protocol refuses a hand that starts more than 2 mm inside a piece. So the pieces must
lie within ``tolerance(mesh) = min(2 mm, 1 % of the bounding-box diagonal)`` of the mesh: the
99th percentile of the distance to the mesh of points sampled on the pieces' surfaces that lie
outside it (:func:`proud_error`, exact closest points). CoACD's own threshold is a concavity
relative to the bounding-box diagonal, which says nothing absolute, so the decomposition runs
in passes: a cheap first pass at ``threshold`` (0.05, CoACD's default), then, while the
criterion is not met, again at half the threshold (at most ``MAX_PASSES``, never below
0.01). The error reached is recorded with the pieces (:attr:`Decomposition.error`,
``criterion_met``): an object on which no pass meets it is still simulated, and says so.

Cheaper CoACD settings than its defaults, each for a stated reason: no manifold pre-processing
of a watertight mesh (CoACD's pre-processing is a voxel remesh at 1/50 of the bounding box, 6
mm on the toy table: it thickens exactly the thin parts the criterion protects; it runs only
for meshes that are not watertight); a search of 50 MCTS iterations at depth 2 and a 1,000-
sample concavity estimate (CoACD's 150, 3 and 2,000 cost about 20 times as much here and the
refinement passes, judged by the error above, do what the deeper search would).

An already convex mesh (its hull has the mesh's volume) is its own single piece and is never
sent to CoACD. A mesh CoACD cannot cut (it raises, or returns no piece) raises
:class:`DecompositionError` with the reason, which the judge records for every grasp of that
object.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

# Defaults: CoACD's own threshold (0.05) and a cap on the piece count that keeps MuJoCo's
# collision cost bounded (each piece is one convex geom tested against the 3 hand boxes).
DEFAULT_THRESHOLD = 0.05
DEFAULT_MAX_PIECES = 32
DEFAULT_RESOLUTION = 1000  # CoACD's concavity sampling (its default 2000; see above)
MCTS_ITERATIONS = 50  # CoACD's default 150
MCTS_DEPTH = 2  # CoACD's default 3
MIN_THRESHOLD = 0.01  # the finest pass (CoACD's documented useful range starts here)
MAX_PASSES = 3  # 0.05, 0.025, 0.0125
TOLERANCE_ABS = 0.002  # m: the protocol's start_penetration
TOLERANCE_REL = 0.01  # of the bounding-box diagonal
ERROR_SAMPLES = 5_000  # points on the pieces for proud_error (50 in its 1 % tail)
CACHE_ENV = "ACBINS_CACHE"  # overrides the cache root (default: $XDG_CACHE_HOME or ~/.cache)
_FORMAT = 2  # bump when the cached file layout or the decomposition procedure changes


class DecompositionError(ValueError):
    """A mesh could not be cut into convex pieces (the reason is the message)."""


@dataclass(frozen=True)
class Decomposition:
    """Convex pieces of one mesh, object frame, metres: ``pieces[k] = (vertices (V, 3) f8,
    faces (F, 3) i4)``; ``seconds`` is what computing them cost (0 read from the cache is not
    reported: ``seconds`` is always the original cost, ``cached`` says whether this call read
    them)."""

    pieces: tuple[tuple[np.ndarray, np.ndarray], ...]
    seconds: float
    cached: bool
    key: str
    error: float = float("nan")  # m: proud_error of the pieces (0 for a convex mesh)
    tolerance: float = float("nan")  # m: what the criterion asked for
    threshold: float = float("nan")  # CoACD's threshold of the pass that was kept
    passes: int = 0  # CoACD runs made (0: convex mesh)
    volume_ratio: float = float("nan")  # summed piece volume / mesh volume (1: no bridging)

    @property
    def criterion_met(self) -> bool:
        return bool(self.error <= self.tolerance)

    @property
    def n_pieces(self) -> int:
        return len(self.pieces)


def default_cache_dir() -> Path:
    """``$ACBINS_CACHE/coacd``, else ``$XDG_CACHE_HOME/acbins/coacd``, else
    ``~/.cache/acbins/coacd``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV]) / "coacd"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "acbins" / "coacd"


def mesh_digest(vertices: np.ndarray, faces: np.ndarray) -> str:
    """sha256 of a mesh's vertices (float64) and faces (int64), C order."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    return h.hexdigest()


def cache_key(mesh: trimesh.Trimesh, threshold: float, max_pieces: int, seed: int) -> str:
    """The cache key of ``mesh`` decomposed with these parameters (hex sha256)."""
    params = json.dumps(
        {"format": _FORMAT, "threshold": float(threshold), "max_pieces": int(max_pieces),
         "resolution": DEFAULT_RESOLUTION, "seed": int(seed), "mcts": [MCTS_ITERATIONS,
         MCTS_DEPTH], "passes": [MAX_PASSES, MIN_THRESHOLD], "tolerance": [TOLERANCE_ABS,
         TOLERANCE_REL], "error": ["closest-inside", ERROR_SAMPLES, 99]},
        sort_keys=True,
    )
    h = hashlib.sha256(mesh_digest(mesh.vertices, mesh.faces).encode())
    h.update(params.encode())
    return h.hexdigest()


def is_convex(mesh: trimesh.Trimesh, rtol: float = 1e-3) -> bool:
    """Whether a watertight ``mesh`` fills its convex hull (volume within ``rtol``)."""
    if not mesh.is_watertight or mesh.volume <= 0:
        return False
    hull = mesh.convex_hull
    return bool(abs(hull.volume - mesh.volume) <= rtol * hull.volume)


def tolerance(mesh: trimesh.Trimesh) -> float:
    """The criterion's bound (m): ``min(TOLERANCE_ABS, TOLERANCE_REL * bounding-box
    diagonal)``."""
    return float(min(TOLERANCE_ABS, TOLERANCE_REL * np.linalg.norm(np.ptp(mesh.vertices, 0))))


def proud_error(mesh: trimesh.Trimesh, pieces, n: int = ERROR_SAMPLES, q: float = 99.0,
                seed: int = 0) -> float:
    """How far the pieces stand outside the mesh (m): the ``q``-th percentile, over ``n``
    points sampled on the pieces' surfaces, of their distance to the mesh surface (exact
    closest point), 0 for a point inside the mesh (a watertight mesh's inside test; for an
    open mesh, the side of the closest face)."""
    hulls = trimesh.util.concatenate([trimesh.Trimesh(v, f, process=False) for v, f in pieces])
    ph, _ = trimesh.sample.sample_surface(hulls, n, seed=seed)
    closest, dist, tri = trimesh.proximity.closest_point(mesh, ph)
    if mesh.is_watertight:
        outside = ~mesh.contains(ph)
    else:
        outside = np.einsum("ij,ij->i", ph - closest, mesh.face_normals[tri]) > 0
    return float(np.percentile(np.where(outside, dist, 0.0), q))


def _volume_ratio(mesh: trimesh.Trimesh, pieces) -> float:
    vol = sum(abs(trimesh.Trimesh(v, f, process=False).volume) for v, f in pieces)
    ref = mesh.volume if mesh.is_watertight and mesh.volume > 0 else mesh.convex_hull.volume
    return float(vol / ref)


def _run_coacd(mesh: trimesh.Trimesh, threshold: float, max_pieces: int, seed: int):
    import coacd

    coacd.set_log_level("error")
    cm = coacd.Mesh(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int32))
    try:
        parts = coacd.run_coacd(
            cm, threshold=float(threshold), max_convex_hull=int(max_pieces),
            preprocess_mode="off" if mesh.is_watertight else "on",
            resolution=DEFAULT_RESOLUTION, mcts_iterations=MCTS_ITERATIONS,
            mcts_max_depth=MCTS_DEPTH, seed=int(seed),
        )
    except Exception as exc:  # CoACD raises RuntimeError and others on broken input
        raise DecompositionError(f"CoACD failed ({type(exc).__name__}: {exc})") from exc
    out = []
    for v, f in parts:
        v = np.asarray(v, np.float64)
        f = np.asarray(f, np.int32)
        if len(v) >= 4 and len(f) >= 4 and np.isfinite(v).all():
            out.append((v, f))
    return out


def convex_pieces(
    mesh: trimesh.Trimesh,
    *,
    threshold: float = DEFAULT_THRESHOLD,
    max_pieces: int = DEFAULT_MAX_PIECES,
    seed: int = 0,
    cache_dir: str | Path | None = None,
) -> Decomposition:
    """Convex pieces of ``mesh`` (object frame, metres), from the cache when this mesh was cut
    with these parameters before, else from CoACD (and then cached). ``cache_dir=None`` uses
    :func:`default_cache_dir`. Raises :class:`DecompositionError` when the mesh has no faces,
    non-finite vertices, or CoACD gives no piece."""
    v = np.asarray(mesh.vertices, np.float64)
    f = np.asarray(mesh.faces)
    if len(f) == 0 or len(v) < 4:
        raise DecompositionError("mesh has no faces")
    if not np.isfinite(v).all():
        raise DecompositionError("mesh has non-finite vertices")
    extent = np.ptp(v, axis=0)
    if np.count_nonzero(extent > 1e-9) < 3:
        raise DecompositionError(f"mesh is flat (extents {extent.round(6).tolist()} m)")
    key = cache_key(mesh, threshold, max_pieces, seed)
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / key[:2] / f"{key}.npz"
    if path.exists():
        try:
            return _read(path, key)
        except Exception:  # a torn or foreign file: compute again and overwrite it
            pass
    t0 = time.perf_counter()
    tol = tolerance(mesh)
    if is_convex(mesh):
        hull = mesh.convex_hull
        pieces = [(np.asarray(hull.vertices, np.float64), np.asarray(hull.faces, np.int32))]
        meta = {"error": 0.0, "tolerance": tol, "threshold": float("nan"), "passes": 0,
                "volume_ratio": 1.0}
    else:
        pieces, meta = _refine(mesh, threshold, max_pieces, seed, tol)
    seconds = time.perf_counter() - t0
    _write(path, pieces, seconds, meta)
    return Decomposition(tuple(pieces), seconds, False, key, **meta)


def _refine(mesh, threshold: float, max_pieces: int, seed: int, tol: float):
    """CoACD passes at ``threshold``, then half of it, ... until :func:`proud_error` meets
    ``tol`` (see the module docstring); the best pass is kept."""
    best = None
    t = float(threshold)
    for k in range(MAX_PASSES):
        pieces = _run_coacd(mesh, t, max_pieces, seed)
        if not pieces:
            raise DecompositionError("CoACD returned no convex piece")
        err = proud_error(mesh, pieces)
        if best is None or err < best[1]["error"]:
            best = (pieces, {"error": err, "tolerance": tol, "threshold": t, "passes": k + 1,
                             "volume_ratio": _volume_ratio(mesh, pieces)})
        best[1]["passes"] = k + 1
        if err <= tol or t / 2 < MIN_THRESHOLD - 1e-12:
            break
        t /= 2
    return best


_META = ("error", "tolerance", "threshold", "passes", "volume_ratio")


def _write(path: Path, pieces, seconds: float, meta: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {"seconds": np.float64(seconds), "n": np.int64(len(pieces)),
              **{f"meta_{k}": np.float64(meta[k]) for k in _META}}
    for k, (v, f) in enumerate(pieces):
        arrays[f"v{k}"] = v
        arrays[f"f{k}"] = f
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    os.replace(tmp, path)  # atomic: a concurrent reader sees the old file or the whole new one


def _read(path: Path, key: str) -> Decomposition:
    with np.load(path) as z:
        n = int(z["n"])
        pieces = tuple((z[f"v{k}"].astype(np.float64), z[f"f{k}"].astype(np.int32))
                       for k in range(n))
        seconds = float(z["seconds"])
        meta = {k: float(z[f"meta_{k}"]) for k in _META if f"meta_{k}" in z}
    if not pieces:
        raise DecompositionError("cached decomposition is empty")
    if "passes" in meta:
        meta["passes"] = int(meta["passes"])
    return Decomposition(pieces, seconds, True, key, **meta)
