"""The methods an evaluation compares and how each asks for bins and scores its samples.

Strategies (GoNet): ``pca``, ``random``, ``topdown``, ``topdown+pca`` (see
:mod:`acbins.evaluate.run` for what each means); a method is named ``gonet[R]/S``,
``graspnet`` or ``graspnet[R]/S`` for a GoNet run of resolution ``R`` and a strategy ``S``.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import numpy as np
import torch

from acbins import se3
from acbins.bins import BinSpec
from acbins.model.evaluator import GraspEvaluator
from acbins.sample import LoadedRun, choose_bins, resample

STRATEGIES = ("pca", "random", "topdown", "topdown+pca")
OBJECT_GRAVITY = np.array([0.0, 0.0, -1.0])  # objects stand on their +z (Acronym, built-in)
SCORE_CHUNK = 64  # grasps per evaluator forward pass (each grasp carries its own cloud)
# Scores are rounded to this many decimals before anything ranks them: float-level noise (the
# chunk a grasp was scored in, another BLAS path) must not reorder samples; ties left by the
# rounding are broken by draw order (acbins.evaluate.metrics.topk_indices: a stable sort).
SCORE_DECIMALS = 5


def gravity_in_camera(camera_pose: np.ndarray, gravity: np.ndarray = OBJECT_GRAVITY) -> np.ndarray:
    """Unit gravity ``(3,)`` in the camera frame of ``camera_pose`` (camera in the object frame,
    OpenCV): ``R_c^T g_obj``, a direction, so the translation plays no part."""
    g = np.asarray(camera_pose, dtype=np.float64)[:3, :3].T @ np.asarray(gravity, float)
    return g / np.linalg.norm(g)


def method_bins(
    spec: BinSpec,
    points: np.ndarray,
    strategy: str,
    n: int,
    gravity: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """Flat bins ``(n,)`` of ``spec`` asked of ``n`` samples under ``strategy`` (one of
    :data:`STRATEGIES`) for the camera-frame cloud ``points`` and gravity (camera frame)."""
    if strategy == "topdown+pca":
        k = n // 3
        top = choose_bins(spec, points, "topdown", k, gravity)
        return np.concatenate([top, choose_bins(spec, points, "pca", n - k)])
    return choose_bins(spec, points, strategy, n, gravity, rng)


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
    return np.round(out, SCORE_DECIMALS)


def run_id(run: LoadedRun) -> str:
    """A run's identity: the first 16 hex digits of SHA-256 over its weights (names, dtypes,
    shapes and bytes, in name order). The same weights give the same id wherever the
    checkpoint lies and whatever else it holds (optimizer state, a weights-only copy), so a
    run's sample stream can be keyed by what the run *is*, not by where it was listed."""
    h = hashlib.sha256()
    state = run.model.state_dict()
    for name in sorted(state):
        t = state[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.numpy().tobytes() if t.dtype != torch.bfloat16 else t.float().numpy().tobytes())
    return h.hexdigest()[:16]


def run_labels(runs: Sequence[LoadedRun]) -> list[str]:
    """One label per GoNet run: its resolution, ``#2``, ``#3`` ... for repeats."""
    labels, seen = [], {}
    for r in runs:
        name = r.spec.name
        seen[name] = seen.get(name, 0) + 1
        labels.append(name if seen[name] == 1 else f"{name}#{seen[name]}")
    return labels


BASELINES = ("bin-mean", "geometric")  # acbins.evaluate.baselines: samplers that learn nothing


def graspnet_suffixes(n: int) -> list[str]:
    """Suffixes of ``n`` GraspNet runs (training seeds): ``""``, ``#2``, ``#3``, ..."""
    return [""] + [f"#{j}" for j in range(2, n + 1)]


def method_names(
    labels: Sequence[str],
    baselines: bool = False,
    refined: bool = False,
    graspnets: Sequence[str] = ("",),
    strategies: Sequence[str] = STRATEGIES,
) -> list[str]:
    """Every method of a report, in table order: GoNet, GraspNet (one row per run: suffixes
    ``graspnets``), GraspNet filtered, then the non-learned baselines (``bin-mean[R]/S``,
    ``geometric[R]/S``) and, with ``refined``, each of those refined by the evaluator
    (``+refine`` appended). GraspNet filtered and the baselines do not depend on the GoNet run
    (every run of a resolution is asked the same bins): one row per resolution, under its
    first run's label (no ``#n``), so each GraspNet run is counted once."""
    firsts = [lab for lab in labels if "#" not in lab]
    out = [f"gonet[{lab}]/{s}" for lab in labels for s in strategies]
    out += [f"graspnet{g}" for g in graspnets]
    out += [f"graspnet{g}[{lab}]/{s}" for g in graspnets for lab in firsts for s in strategies]
    if baselines:
        out += [f"{b}[{lab}]/{s}" for b in BASELINES for lab in firsts for s in strategies]
    if refined:
        out += [f"{m}+refine" for m in list(out)]
    return out
