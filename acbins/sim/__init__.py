"""The physics judge: Acronym's shake test in MuJoCo (see :mod:`acbins.sim.protocol`).

``judge_grasps(mesh, poses)`` (object frame, metres) is the entry point; the modules are
:mod:`~acbins.sim.decompose` (CoACD convex pieces, cached), :mod:`~acbins.sim.model` (the MuJoCo
scene), :mod:`~acbins.sim.protocol` (close, then shake; an unstable run re-run at a smaller step,
else its outcome unknown) and :mod:`~acbins.sim.judge`; :mod:`~acbins.sim.warp_backend` runs the
same protocol on MuJoCo Warp (optional extra ``gpu``). Importing this package imports MuJoCo
lazily (only :func:`judge_grasps` does)."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from acbins.sim.judge import JudgeResult


def judge_grasps(mesh, poses, **kwargs) -> JudgeResult:
    """See :func:`acbins.sim.judge.judge_grasps`."""
    from acbins.sim.judge import judge_grasps as _judge

    return _judge(mesh, poses, **kwargs)


def __getattr__(name: str):
    if name == "PhysicsJudge":  # the reusable per-object judge, imported on first use
        from acbins.sim.judge import PhysicsJudge

        return PhysicsJudge
    raise AttributeError(name)


__all__ = ["PhysicsJudge", "judge_grasps"]
