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

from acbins.bins import BinSpec
from acbins.model.sample import LoadedRun, choose_bins, score_grasps

STRATEGIES = ("pca", "random", "topdown", "topdown+pca")
OBJECT_GRAVITY = np.array([0.0, 0.0, -1.0])  # objects stand on their +z (Acronym, built-in)
# Scores are rounded to this many decimals before anything ranks them: float-level noise (the
# chunk a grasp was scored in, another BLAS path) must not reorder samples; ties left by the
# rounding are broken by draw order (acbins.model.grasp_metrics.topk_indices: a stable sort).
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


def scores_of(
    evaluator: LoadedRun, points: np.ndarray, poses: np.ndarray, seed: int = 0
) -> np.ndarray:
    """:func:`acbins.model.sample.score_grasps` rounded to :data:`SCORE_DECIMALS`: what
    ``acbins evaluate`` ranks (top-k, the success-coverage curves)."""
    return np.round(score_grasps(evaluator, points, poses, seed), SCORE_DECIMALS)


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
