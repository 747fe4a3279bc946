"""Sampling grasps from a trained GoNet / GraspNet run (``acbins sample``).

Input: a point cloud in the camera frame (OpenCV axes, metres). The cloud is resampled to the
number of points the model was trained with, centred on its mean (as in training), M latents
are drawn from N(0, I) and decoded in the asked bin(s); the grasps are shifted back, so every
output is in the input's camera frame. Bin selection (GoNet): ``pca`` takes the bins of +v2
then -v2 (the cloud's second principal axis; half the samples each), ``topdown`` the bin of the
gravity direction, ``random`` one bin drawn uniformly, ``P,Y`` the bin ``[c_pitch, c_yaw]``.
An evaluator run, when given, scores each grasp (success probability; :func:`score_grasps`
scores any grasps of a cloud).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from acbins import se3
from acbins.bins import BinSpec
from acbins.errors import SourceError, UsageError
from acbins.model import checkpoint
from acbins.model.cvae import GraspCVAE, ModelConfig, build_model
from acbins.model.evaluator import GraspEvaluator

DEFAULT_GRAVITY = (0.0, 1.0, 0.0)  # OpenCV camera, level: +y is down
SCORE_CHUNK = 64  # grasps per evaluator forward pass (each grasp carries its own cloud)


@dataclass
class LoadedRun:
    """A trained model and what its checkpoint says about it."""

    model: torch.nn.Module
    config: ModelConfig
    spec: BinSpec
    n_points: int
    checkpoint: Path


def load_cloud(path: str | Path) -> np.ndarray:
    """Points ``(N, 3)`` float64 of a ``.npy``, ``.npz`` (key ``points``, else its only array)
    or ``.ply`` file; non-finite rows dropped."""
    path = Path(path)
    try:
        if path.suffix == ".npy":
            pts = np.load(path)
        elif path.suffix == ".npz":
            with np.load(path) as z:
                keys = list(z.keys())
                if "points" in z:
                    pts = z["points"]
                elif len(keys) == 1:
                    pts = z[keys[0]]
                else:
                    raise SourceError(path, f"no 'points' array among {keys}")
        elif path.suffix == ".ply":
            import trimesh

            pts = np.asarray(trimesh.load(path, process=False).vertices)
        else:
            raise SourceError(path, "point clouds must be .npy, .npz or .ply")
    except (OSError, ValueError) as e:
        if isinstance(e, SourceError):
            raise
        raise SourceError(path, f"cannot read the point cloud: {e}") from None
    pts = np.asarray(pts, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise SourceError(path, f"points must be (N, 3), got {np.shape(pts)}")
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) < 3:
        raise SourceError(path, f"need at least 3 finite points, got {len(pts)}")
    return pts


def load_run(run: str | Path, device: str | torch.device = "cpu") -> LoadedRun:
    """The model of a run folder (``best.pt``, else ``last.pt``) or of a checkpoint file."""
    run = Path(run)
    ck_path = run
    if run.is_dir():
        ck_path = run / "best.pt" if (run / "best.pt").is_file() else run / "last.pt"
    if not ck_path.is_file():
        raise SourceError(run, "no checkpoint (best.pt or last.pt) here")
    ck = checkpoint.load(ck_path, map_location=device)  # never runs code from the file
    config = ModelConfig.from_dict(ck.meta["model_config"])
    model = build_model(config).to(device)
    model.load_state_dict(ck.model)
    model.eval()
    spec = BinSpec.from_dict(ck.meta["bin_spec"])
    return LoadedRun(model, config, spec, int(ck.meta["store"]["counts"]["points"]), ck_path)


def parse_gravity(text: str | None) -> np.ndarray:
    """``"X,Y,Z"`` -> unit gravity ``(3,)`` in the camera frame (default: +y, a level camera)."""
    try:
        g = np.asarray(DEFAULT_GRAVITY if text is None else [float(v) for v in text.split(",")])
    except ValueError:
        g = np.zeros(0)
    if g.shape != (3,) or not np.isfinite(g).all() or np.linalg.norm(g) == 0:
        raise UsageError(f"gravity must be three numbers X,Y,Z, not all zero; got {text!r}")
    return g / np.linalg.norm(g)


def choose_bins(
    spec: BinSpec,
    points: np.ndarray,
    how: str,
    n: int,
    gravity: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Flat bins ``(n,)`` int64 asked of ``n`` samples: ``pca`` (first half the bin of +v2,
    then -v2), ``topdown`` (gravity's bin), ``random`` (one uniform bin) or ``"P,Y"``."""
    if how == "pca":
        both, _ = spec.pca_bins(points)
        return np.where(np.arange(n) < (n + 1) // 2, both[0], both[1]).astype(np.int64)
    if how == "topdown":
        g = parse_gravity(None) if gravity is None else gravity
        return np.full(n, int(spec.topdown_bin(g)), dtype=np.int64)
    if how == "random":
        rng = rng or np.random.default_rng(0)
        return np.full(n, int(rng.integers(spec.n_bins)), dtype=np.int64)
    try:
        p, y = (int(v) for v in how.split(","))
    except ValueError:
        raise UsageError(f"--bins must be pca, topdown, random or P,Y; got {how!r}") from None
    try:
        flat = int(spec.flat(np.array([p, y])))
    except ValueError as e:  # outside the run's bins
        raise UsageError(f"--bins {how}: {e}") from None
    return np.full(n, flat, dtype=np.int64)


def resample(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points of the cloud: a random subset when it has more, repeats when fewer."""
    if len(points) >= n:
        return points[rng.choice(len(points), n, replace=False)]
    return np.resize(points[rng.permutation(len(points))], (n, 3))


@torch.no_grad()
def sample_grasps(
    run: LoadedRun,
    points: np.ndarray,
    bins: np.ndarray,
    evaluator: LoadedRun | None = None,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """Decode ``len(bins)`` grasps for the camera-frame cloud ``points (N, 3)``, asking flat
    bin ``bins[i]`` of sample ``i`` (GraspNet ignores it). Returns camera-frame ``poses``
    ``(M, 4, 4)``, ``grasps7`` ``(M, 7)``, ``asked`` ``(M,)``, ``bin`` ``(M, 2)`` (the bin each
    sample landed in), ``in_bin`` ``(M,)`` and ``scores`` ``(M,)`` (NaN without evaluator)."""
    model = run.model
    if not isinstance(model, GraspCVAE):
        raise ValueError(f"{run.checkpoint} holds a {run.config.kind}, not a grasp sampler")
    rng = np.random.default_rng(seed)
    device = next(model.parameters()).device
    cloud = resample(np.asarray(points, dtype=np.float64), run.n_points, rng)
    shift = cloud.mean(axis=0)
    xyz = torch.from_numpy((cloud - shift).astype(np.float32))[None].to(device)
    spec = run.spec
    labels = torch.from_numpy(spec.unflat(bins).astype(np.int64))[None].to(device)
    gen = torch.Generator(device=device).manual_seed(seed)
    g7 = model.sample(xyz, len(bins), labels if model.spec is not None else None, gen)
    scores = np.full(len(bins), np.nan)
    if evaluator is not None:
        if not isinstance(evaluator.model, GraspEvaluator):
            raise ValueError(f"{evaluator.checkpoint} is not an evaluator run")
        scores = torch.sigmoid(evaluator.model(xyz, g7))[0].cpu().double().numpy()
    out7 = g7[0].cpu().double().numpy()
    out7[:, :3] += shift
    poses = se3.pose_from_7(out7)
    label = spec.label_poses(poses)
    return {
        "poses": poses,
        "grasps7": se3.pose_to_7(poses),
        "asked": np.asarray(bins, dtype=np.int64),
        "bin": label,
        "in_bin": spec.flat(label) == bins,
        "scores": scores,
    }


def save_samples(path: str | Path, run: LoadedRun, samples: dict[str, np.ndarray]) -> Path:
    """Write :func:`sample_grasps`' output to the ``.npz`` at ``path`` (folders made), with the
    run's resolution as ``spec`` (``y8p4``): what ``acbins view --sample`` reads."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, spec=run.spec.name, **samples)
    return path


@torch.no_grad()
def score_grasps(
    evaluator: LoadedRun, points: np.ndarray, poses: np.ndarray, seed: int = 0
) -> np.ndarray:
    """Evaluator success probabilities ``(M,)`` of camera-frame grasps ``poses (M, 4, 4)`` for
    the camera-frame cloud ``points (N, 3)``; the cloud is resampled and centred as in training,
    the grasps shifted alike, and scored in chunks of :data:`SCORE_CHUNK` (memory)."""
    model = evaluator.model
    if not isinstance(model, GraspEvaluator):
        raise ValueError(f"{evaluator.checkpoint} is not an evaluator run")
    rng = np.random.default_rng(seed)
    cloud = resample(np.asarray(points, dtype=np.float64), evaluator.n_points, rng)
    shift = cloud.mean(axis=0)
    device = next(model.parameters()).device
    xyz = torch.from_numpy((cloud - shift).astype(np.float32))[None].to(device)
    g7 = se3.pose_to_7(np.asarray(poses, dtype=np.float64))
    g7[:, :3] -= shift
    g7t = torch.from_numpy(g7.astype(np.float32)).to(device)
    out = np.empty(len(g7))
    for s in range(0, len(g7), SCORE_CHUNK):
        logits = model(xyz, g7t[None, s : s + SCORE_CHUNK])
        out[s : s + SCORE_CHUNK] = torch.sigmoid(logits)[0].cpu().double().numpy()
    return out
