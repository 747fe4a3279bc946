"""Who decides whether a grasp succeeds in ``acbins evaluate`` (``--judge``).

A judge is a function of object-frame grasp poses ``(N, 4, 4)`` (the object's mesh frame, scale
applied; Panda grasp frame) returning success booleans ``(N,)``; :func:`make_judges` builds the
judges of one object from its mesh:

* ``oracle``: :class:`acbins.grasps.oracle.GraspOracle` on the full mesh (collision, contact,
  friction cone) judges every sample; what labelled the built-in data.
* ``physics``: the physics judge (Acronym's shake test in MuJoCo, :class:`acbins.sim.PhysicsJudge`,
  its scene built once per object) judges every kept sample, or with ``--judge-subset N``
  the first N kept samples of each trial and its top-k (:mod:`acbins.evaluate.subset`).
  About 80 grasps/s a core (BENCHMARKS.md).
* ``both``: the oracle judges every sample, and the physics judge *also* judges the top-k
  grasps of every trial (at most ``topk`` each), reported beside the oracle's top-k success as
  ``topk_success_physics``.

Both come from the one judge seam, :func:`acbins.grasps.judges.make_judge`; a test may pass a
plain function ``f(mesh, poses) -> bool (N,)`` as the physics judge. Where MuJoCo or CoACD cannot
be imported, asking for it is refused with a clear error (exit code 2).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np

from acbins.grasps.judges import (
    JUDGE_NAMES,
    JudgeName,
    JudgeUnavailable,
    check_available,
    make_judge,
)

if TYPE_CHECKING:  # the CLI reads EvaluateJudge for --help: no trimesh then
    import trimesh


class EvaluateJudge(StrEnum):
    """``acbins evaluate --judge``: the seam's judges, and ``both``."""

    oracle = JudgeName.oracle.value
    physics = JudgeName.physics.value
    both = "both"


JUDGES: tuple[str, ...] = (*JUDGE_NAMES, EvaluateJudge.both.value)

Judge = Callable[[np.ndarray], np.ndarray]


def physics_function() -> Callable[..., np.ndarray]:
    """``f(mesh, poses, object_info) -> success (N,)`` of the physics judge, building one
    judge per mesh and reusing it (its scene costs ~0.3 s, a grasp ~13 ms), or
    :class:`JudgeUnavailable`. ``object_info``: the object's grasp-file properties (Acronym's
    ``object/`` group), as ``acbins synth --judge physics`` and the hard negatives use them."""
    check_available(JudgeName.physics.value)
    made: dict[int, Any] = {}

    def judge(mesh: trimesh.Trimesh, poses: np.ndarray, object_info: dict | None) -> np.ndarray:
        key = id(mesh)
        if key not in made:
            made.clear()  # one object at a time: keep only the current mesh's scene
            made[key] = (mesh, make_judge(JudgeName.physics.value, mesh,
                                          object_info=object_info))  # fmt: skip
        return made[key][1].label(poses)

    return judge


@dataclass
class Judges:
    """One object's judges: ``primary`` judges every sample that is judged (success, AUC,
    top-k); ``topk`` (``both`` only) judges the top-k grasps again."""

    kind: str
    primary: Judge
    topk: Judge | None = None


def check_judge(kind: str) -> None:
    """Refuse an unknown judge, or one that is not available, before any work."""
    if kind not in JUDGES:
        raise JudgeUnavailable(f"--judge must be one of {', '.join(JUDGES)}, got {kind!r}")
    if kind != "oracle":
        physics_function()


def make_judges(kind: str, mesh: trimesh.Trimesh,
                physics: Callable[..., np.ndarray] | None = None,
                object_info: dict | None = None) -> Judges:  # fmt: skip
    """The judges of ``kind`` for ``mesh`` (object frame). ``physics``: the physics function
    (default :func:`physics_function`; tests pass their own ``f(mesh, poses, object_info)``).
    ``object_info``: the object's grasp-file
    properties (:meth:`acbins.store.reader.Store.object_info`), which the physics judge
    simulates with (mass, centre of mass, inertia, friction, density); None: the mesh's own
    mass at Acronym's density and friction."""
    check_judge(kind) if physics is None else None
    if kind == "oracle":
        return Judges(kind, make_judge(JudgeName.oracle.value, mesh).label)
    fn = physics or physics_function()

    def phys(poses: np.ndarray) -> np.ndarray:
        poses = np.asarray(poses, dtype=np.float64)
        if len(poses) == 0:
            return np.zeros(0, dtype=bool)
        return np.asarray(fn(mesh, poses, object_info), dtype=bool).reshape(len(poses))

    if kind == "physics":
        return Judges(kind, phys)
    return Judges(kind, make_judge(JudgeName.oracle.value, mesh).label, phys)


__all__ = ["JUDGES", "EvaluateJudge", "JudgeUnavailable", "Judges", "check_judge",
           "make_judges", "physics_function"]  # fmt: skip
