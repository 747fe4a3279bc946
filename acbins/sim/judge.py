"""The physics judge: is a Panda grasp on a mesh a good grasp, by Acronym's shake test in MuJoCo?

:func:`judge_grasps` is the one entry point (for ``check-labels``, ``relabel``, ``synth`` and
``evaluate``): a mesh in the object frame (metres) and grasps ``(N, 4, 4)`` in the same frame
give a success flag and a reason per grasp, and Acronym's four motion measures. The steps:

1. poses that are not finite rigid transforms get ``INVALID_POSE`` (never simulated);
2. the mesh is cut into convex pieces (:mod:`acbins.sim.decompose`, cached); a mesh that cannot
   be cut gives every grasp ``NO_MESH``;
3. the scene (:mod:`acbins.sim.model`) and the shake test (:mod:`acbins.sim.protocol`) run;
   a hand starting inside the object gives ``PENETRATION``, a simulation that blows up
   ``UNSTABLE``.

Only grasps with reason ``OK`` can succeed: nothing that was not simulated is ever labelled a
success.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from acbins import se3
from acbins.sim.decompose import DEFAULT_MAX_PIECES, DEFAULT_THRESHOLD, convex_pieces
from acbins.sim.model import SceneParams, build_scene, mass_properties
from acbins.sim.protocol import REASON_TEXT, ShakeParams, SimReason, shake_test


@dataclass(frozen=True)
class JudgeResult:
    """Per grasp ``(N,)``: ``success`` bool, ``reason`` :class:`SimReason` codes, the four
    motion measures (``qualities``); and what it cost."""

    success: np.ndarray
    reason: np.ndarray
    qualities: dict[str, np.ndarray]
    steps_per_grasp: int
    decompose_seconds: float  # what cutting this mesh cost (when it was computed, not read)
    decompose_cached: bool
    n_pieces: int
    sim_seconds: float  # wall time of the simulation of all grasps here
    sim_cpu_seconds: float = 0.0  # this process's CPU time for the same (a busy machine
    # inflates wall time, not this)
    error: str | None = None  # why the whole object could not be simulated, if it could not
    info: dict = field(default_factory=dict)
    rerun: np.ndarray | None = None  # (N,) bool: blew up once and was run at a smaller step
    steps_run: np.ndarray | None = None  # (N,) steps simulated (early exits, re-runs)

    @property
    def known(self) -> np.ndarray:
        """``(N,)`` bool: the judge has an answer (success or failure). False where the
        simulation stayed unstable (``UNSTABLE``: unknown, to be counted apart, never as a
        failure) or where the grasp was not judged (``NOT_JUDGED``)."""
        return (self.reason != SimReason.UNSTABLE) & (self.reason != SimReason.NOT_JUDGED)

    @property
    def reasons(self) -> list[str]:
        """A text per grasp: ``"ok"`` or why it was not simulated."""
        return [REASON_TEXT[SimReason(int(r))] for r in self.reason]

    @property
    def simulated(self) -> np.ndarray:
        return self.reason == SimReason.OK


def _mesh_mass_inputs(mesh: trimesh.Trimesh):
    if mesh.is_watertight and mesh.volume > 0:
        return mesh.volume, mesh.center_mass, mesh.moment_inertia / mesh.density
    hull = mesh.convex_hull  # an open mesh: its hull's mass properties, stated as such
    return hull.volume, hull.center_mass, hull.moment_inertia / hull.density


class PhysicsJudge:
    """The shake test for one object, its scene built once: call :meth:`judge` as often as
    needed (``acbins evaluate`` judges a few grasps per trial; building the scene costs ~0.3 s,
    simulating a grasp 7-18 ms of CPU, docs/physics/speed.md). Arguments as
    :func:`judge_grasps`; never raises for a bad mesh (every grasp then gets ``NO_MESH`` and
    :attr:`error` says why). ``backend="warp"`` runs the grasps as a batch of MuJoCo Warp
    worlds on ``device`` (:mod:`acbins.sim.warp_backend`, the optional extra ``gpu``)."""

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        *,
        object_info: dict | None = None,
        scene: SceneParams | None = None,
        shake: ShakeParams | None = None,
        cache_dir: str | Path | None = None,
        threshold: float = DEFAULT_THRESHOLD,
        max_pieces: int = DEFAULT_MAX_PIECES,
        backend: str = "cpu",
        device: str | None = None,
    ):
        from acbins.sim.decompose import DecompositionError

        if backend not in ("cpu", "warp"):
            raise ValueError(f"backend must be 'cpu' or 'warp', got {backend!r}")
        self.backend, self.device = backend, device

        info = dict(object_info or {})
        params = scene or SceneParams()
        overrides = {}
        for key in ("friction", "density"):
            v = info.get(key)
            if v is not None and np.size(v) == 1 and np.isfinite(float(v)) and float(v) > 0:
                overrides[key] = float(v)
        if overrides:
            params = dataclasses.replace(params, **overrides)
        self.params = params
        self.shake = shake or ShakeParams()
        self.error: str | None = None
        self.scene = None
        self.decomposition = None
        self.mass = None
        try:
            self.decomposition = convex_pieces(mesh, threshold=threshold,
                                               max_pieces=max_pieces, cache_dir=cache_dir)
            volume, com, inertia_unit = _mesh_mass_inputs(mesh)
            self.mass = mass_properties(volume, com, inertia_unit, params.density, info)
            self.scene = build_scene(self.decomposition.pieces, self.mass, params,
                                     centre_body=True)
        except (DecompositionError, ValueError) as exc:
            self.error = f"{type(exc).__name__}: {exc}"

    def judge(self, poses: np.ndarray) -> JudgeResult:
        """Shake-test grasps ``poses (N, 4, 4)`` (object frame, metres)."""
        poses = np.asarray(poses, dtype=np.float64)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            raise ValueError(f"poses must be (N, 4, 4), got {poses.shape}")
        N = poses.shape[0]
        valid = se3.rigidity_error(poses) <= se3.RIGID_ATOL
        if self.scene is None:
            reason = np.where(valid, SimReason.NO_MESH, SimReason.INVALID_POSE).astype(np.uint8)
            nan = np.full(N, np.nan)
            return JudgeResult(
                np.zeros(N, bool), reason,
                {"object_in_gripper": np.zeros(N, np.int8), **{k: nan.copy() for k in _MOTION}},
                0, 0.0, False, 0, 0.0, 0.0, self.error,
                rerun=np.zeros(N, bool), steps_run=np.zeros(N, np.int64),
            )
        t0, c0 = time.perf_counter(), time.process_time()
        if self.backend == "warp":  # optional: pip install 'acbins[gpu]'
            from acbins.sim.warp_backend import shake_test_warp

            res = shake_test_warp(self.scene, poses, self.shake, valid=valid,
                                  device=self.device)
        else:
            res = shake_test(self.scene, poses, self.shake, valid=valid)
        sim_s, cpu_s = time.perf_counter() - t0, time.process_time() - c0
        dec = self.decomposition
        return JudgeResult(
            success=res.success & (res.reason == SimReason.OK),
            reason=res.reason,
            qualities=res.qualities(),
            steps_per_grasp=res.steps,
            decompose_seconds=dec.seconds,
            decompose_cached=dec.cached,
            n_pieces=dec.n_pieces,
            sim_seconds=sim_s,
            sim_cpu_seconds=cpu_s,
            info={"mass": self.mass.mass, "friction": self.params.friction,
                  "density": self.params.density},
            rerun=res.rerun,
            steps_run=res.steps_run,
        )


def judge_grasps(
    mesh: trimesh.Trimesh,
    poses: np.ndarray,
    *,
    object_info: dict | None = None,
    scene: SceneParams | None = None,
    shake: ShakeParams | None = None,
    cache_dir: str | Path | None = None,
    threshold: float = DEFAULT_THRESHOLD,
    max_pieces: int = DEFAULT_MAX_PIECES,
) -> JudgeResult:
    """Shake-test grasps ``poses (N, 4, 4)`` (object frame, metres) on ``mesh`` (object frame,
    metres: an Acronym mesh after ``object/scale``).

    ``object_info`` is an Acronym file's ``object/`` group (``mass``, ``com``, ``inertia``,
    ``density``, ``friction``); where it gives them they are used, else density 150 kg/m^3 and
    friction 1.0 (Acronym's values). ``cache_dir`` holds the convex decompositions (default
    :func:`acbins.sim.decompose.default_cache_dir`). Returns success (bool), reason codes and
    the motion measures per grasp; never raises for a bad mesh or pose (the reason says what
    was wrong). For many calls on one object, :class:`PhysicsJudge` builds the scene once.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"poses must be (N, 4, 4), got {poses.shape}")
    return PhysicsJudge(
        mesh, object_info=object_info, scene=scene, shake=shake, cache_dir=cache_dir,
        threshold=threshold, max_pieces=max_pieces,
    ).judge(poses)


_MOTION = (
    "object_motion_during_closing_linear",
    "object_motion_during_closing_angular",
    "object_motion_during_shaking_linear",
    "object_motion_during_shaking_angular",
)
