"""Convex pieces of an object mesh for the physics judge: CoACD, once per mesh, cached on disk.

MuJoCo collides meshes as their convex hulls, so a concave object (a mug's cavity, its handle)
must be given as a set of convex pieces. CoACD (Wei et al., SIGGRAPH 2022; the ``coacd`` wheel)
cuts the mesh into pieces whose concavity is below ``threshold`` (a fraction of the mesh's
bounding-box diagonal). That costs seconds to minutes per object, so the pieces are cached by
the sha256 of the mesh's vertices and faces (float64/int64 bytes, object frame, after scaling)
together with the parameters: the same mesh at the same settings is decomposed once.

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
DEFAULT_RESOLUTION = 2000  # CoACD's sampling resolution (its default)
CACHE_ENV = "ACBINS_CACHE"  # overrides the cache root (default: $XDG_CACHE_HOME or ~/.cache)
_FORMAT = 1  # bump when the cached file layout changes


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
         "resolution": DEFAULT_RESOLUTION, "seed": int(seed)},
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


def _run_coacd(mesh: trimesh.Trimesh, threshold: float, max_pieces: int, seed: int):
    import coacd

    coacd.set_log_level("error")
    cm = coacd.Mesh(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int32))
    try:
        parts = coacd.run_coacd(
            cm, threshold=float(threshold), max_convex_hull=int(max_pieces),
            resolution=DEFAULT_RESOLUTION, seed=int(seed),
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
    if is_convex(mesh):
        hull = mesh.convex_hull
        pieces = [(np.asarray(hull.vertices, np.float64), np.asarray(hull.faces, np.int32))]
    else:
        pieces = _run_coacd(mesh, threshold, max_pieces, seed)
    seconds = time.perf_counter() - t0
    if not pieces:
        raise DecompositionError("CoACD returned no convex piece")
    _write(path, pieces, seconds)
    return Decomposition(tuple(pieces), seconds, False, key)


def _write(path: Path, pieces, seconds: float) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {"seconds": np.float64(seconds), "n": np.int64(len(pieces))}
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
    if not pieces:
        raise DecompositionError("cached decomposition is empty")
    return Decomposition(pieces, seconds, True, key)
