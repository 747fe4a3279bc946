"""The methods an evaluation compares and how each asks for bins and scores its samples.

Strategies (GoNet): ``pca``, ``random``, ``topdown``, ``topdown+pca`` (see
:mod:`acbins.evaluate.run` for what each means); a method is named ``gonet[R]/S``,
``graspnet`` or ``graspnet[R]/S`` for a GoNet run of resolution ``R`` and a strategy ``S``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from acbins.bins import BinSpec
from acbins.model.sample import LoadedRun, choose_bins

STRATEGIES = ("pca", "random", "topdown", "topdown+pca")
OBJECT_GRAVITY = np.array([0.0, 0.0, -1.0])  # objects stand on their +z (Acronym, built-in)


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
) -> list[str]:
    """Every method of a report, in table order: GoNet, GraspNet (one row per run: suffixes
    ``graspnets``), GraspNet filtered, then the non-learned baselines (``bin-mean[R]/S``,
    ``geometric[R]/S``) and, with ``refined``, each of those refined by the evaluator
    (``+refine`` appended)."""
    out = [f"gonet[{lab}]/{s}" for lab in labels for s in STRATEGIES]
    out += [f"graspnet{g}" for g in graspnets]
    out += [f"graspnet{g}[{lab}]/{s}" for g in graspnets for lab in labels for s in STRATEGIES]
    if baselines:  # once per resolution: under its first run's label (no "#n")
        firsts = [lab for lab in labels if "#" not in lab]
        out += [f"{b}[{lab}]/{s}" for b in BASELINES for lab in firsts for s in STRATEGIES]
    if refined:
        out += [f"{m}+refine" for m in list(out)]
    return out
