"""Executing one grasp in MuJoCo with the support present: settle, approach, close, lift,
return to the start pose, rotate the hand by +-90 degrees; success when the object is still in
the hand.

The scene is the physics judge's (:func:`acbins.sim.model.build_scene`: the Panda hand as a
free body welded to a commanded (mocap) pose, coupled fingers closing with 70 N each, the
object's convex pieces with its mass properties), with the scene's support boxes added as
static geoms that both hand and object touch, and gravity on (-z of the world). Frames: the
scene's world frame (:mod:`acbins.pick.scene`), metres, seconds.

The hand follows the arm's end-effector path; the arm's links themselves are not simulated
(their reachability and collisions are checked by :mod:`acbins.pick.arm` at the pre-grasp and
the grasp). The motion (every segment a straight line in position and a slerp in rotation, at
``speed`` m/s and at least ``min_segment_s``):

1. ``settle`` (before anything is seen): the object is dropped from 1 mm and rests for
   ``settle_s`` with the hand far away; its final pose is the scene's resting pose.
2. ``approach``: pre-grasp -> grasp with open fingers. The hand pressing into the support
   (penetration > ``contact_tol``) or the object pushed more than ``knock_tol`` before the
   fingers close is a **collision** (the paper's first failure case).
3. ``close`` (``close_s``), 4. ``lift`` straight up by ``lift`` (in a shelf: up to half the
   room left above the object, then out of the shelf toward the robot), 5. ``return`` to the
   start pose (the arm's ready pose), 6. ``rotate`` about the approach axis to +90 degrees,
   to -90 and back to 0 (``rotate_s`` per quarter turn), 7. ``hold`` ``hold_s``.

Success: at the end both fingers touch the object (within ``contact_tol``) and it hangs above
the support; else **slip** (the paper's second case). A state with NaNs or exploding speeds is
**unstable**.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from acbins import se3
from acbins.pick.scene import PickScene
from acbins.sim.model import HAND_GROUP, OBJECT_GROUP, Scene, SceneParams, build_scene

GRAVITY = 9.81
ENV_CONTYPE = HAND_GROUP | OBJECT_GROUP  # the support meets hand and object, not itself
FAR = np.array([0.0, 0.0, 2.0])  # where the hand waits while the object settles


@dataclass(frozen=True)
class ExecParams:
    """The motion of the module docstring (SI units)."""

    settle_s: float = 0.4
    speed: float = 0.5
    min_segment_s: float = 0.1
    close_s: float = 0.25
    lift: float = 0.10
    rotate_s: float = 0.3
    hold_s: float = 0.2
    contact_tol: float = 0.001
    knock_tol: float = 0.03
    max_speed: float = 20.0


OUTCOMES = ("success", "collision", "slip", "unstable")


@dataclass(frozen=True)
class Execution:
    """What one executed grasp did: ``outcome`` (one of :data:`OUTCOMES`), the phase it failed
    in (``""`` on success), the object's final world pose and the simulated steps."""

    outcome: str
    phase: str
    object_final: np.ndarray
    steps: int

    @property
    def success(self) -> bool:
        return self.outcome == "success"


def _add_env(scene: PickScene, params: SceneParams):
    def extend(spec: mujoco.MjSpec) -> None:
        for b in scene.boxes:
            g = spec.worldbody.add_geom()
            g.name = f"env_{b.name}"
            g.type = mujoco.mjtGeom.mjGEOM_BOX
            g.size = np.asarray(b.extents, float) / 2
            g.pos = np.asarray(b.centre, float)
            g.contype, g.conaffinity = ENV_CONTYPE, 0
            g.condim = 3
            g.friction = [params.friction, 0.005, 0.0001]
            g.solref = [params.solref_timeconst, 1.0]
            g.solimp = list(params.contact_solimp)
    return extend


class Executor:
    """The execution scene of one object in one :class:`PickScene` (``pieces`` and ``mass``
    as :func:`acbins.sim.model.build_scene` takes them, object frame)."""

    def __init__(self, pieces, mass, scene: PickScene, params: SceneParams = SceneParams(),
                 motion: ExecParams = ExecParams()):
        self.sim: Scene = build_scene(pieces, mass, params, extend=_add_env(scene, params))
        m = self.sim.model
        m.opt.gravity[:] = [0.0, 0.0, -GRAVITY]
        self.scene = scene
        self.motion = motion
        self.data = mujoco.MjData(m)
        self.env = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"env_{b.name}")
                    for b in scene.boxes}
        self.hand_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "hand")
        self.object_pose = np.asarray(scene.object_pose, float)

    # -- state helpers ---------------------------------------------------------------------------
    def _place(self, hand: np.ndarray, obj: np.ndarray) -> None:
        m, d, s = self.sim.model, self.data, self.sim
        mujoco.mj_resetData(m, d)
        h, o = s.hand_qpos, s.object_qpos
        d.qpos[h:h + 3] = hand[:3, 3]
        d.qpos[h + 3:h + 7] = se3.quat_from_matrix(hand[:3, :3])
        d.qpos[o:o + 3] = obj[:3, 3]
        d.qpos[o + 3:o + 7] = se3.quat_from_matrix(obj[:3, :3])
        d.mocap_pos[0] = hand[:3, 3]
        d.mocap_quat[0] = d.qpos[h + 3:h + 7]
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)

    def _object_pose(self) -> np.ndarray:
        o = self.sim.object_qpos
        T = np.eye(4)
        T[:3, :3] = se3.matrix_from_quat(self.data.qpos[o + 3:o + 7])
        T[:3, 3] = self.data.qpos[o:o + 3]
        return T

    def _contacts(self):
        """(hand-support penetration (m), finger -x touches, finger +x touches, object on
        support) at the current state."""
        d, s = self.data, self.sim
        _, fneg, fpos = s.hand_geoms
        hand = set(s.hand_geoms)
        obj = set(s.object_geoms)
        pen, tn, tp, on = 0.0, False, False, False
        tol = self.motion.contact_tol
        for k in range(d.ncon):
            c = d.contact[k]
            g = {int(c.geom1), int(c.geom2)}
            if g & self.env and g & hand:
                pen = max(pen, -float(c.dist))
            if g & obj:
                if g & self.env:
                    on = True
                if fneg in g and c.dist <= tol:
                    tn = True
                if fpos in g and c.dist <= tol:
                    tp = True
        return pen, tn, tp, on

    def _bad(self) -> bool:
        d = self.data
        ov = self.sim.object_qvel
        return (not np.isfinite(d.qpos).all()) or np.linalg.norm(d.qvel[ov:ov + 3]) > \
            self.motion.max_speed

    def _run(self, poses: list[np.ndarray], durations: list[float], ctrl: float, check=None):
        """Move the commanded hand through ``poses`` (the first is where it is) in
        ``durations`` seconds each; ``check()`` after every step may return a failure."""
        m, d = self.sim.model, self.data
        dt = float(m.opt.timestep)
        d.ctrl[:] = ctrl
        steps = 0
        for a, b, dur in zip(poses[:-1], poses[1:], durations, strict=True):
            n = max(1, round(dur / dt))
            qa, qb = se3.quat_from_matrix(a[:3, :3]), se3.quat_from_matrix(b[:3, :3])
            for k in range(1, n + 1):
                t = k / n
                s = 0.5 - 0.5 * np.cos(np.pi * t)  # smooth start and stop
                d.mocap_pos[0] = (1 - s) * a[:3, 3] + s * b[:3, 3]
                d.mocap_quat[0] = _slerp(qa, qb, s)
                mujoco.mj_step(m, d)
                steps += 1
                if (steps % 10 == 0 or k == n) and self._bad():
                    return "unstable", steps
                if check is not None:
                    why = check()
                    if why:
                        return why, steps
        return "", steps

    def _segment_s(self, a: np.ndarray, b: np.ndarray) -> float:
        return max(self.motion.min_segment_s, float(np.linalg.norm(b[:3, 3] - a[:3, 3]))
                   / self.motion.speed)

    # -- the protocol ----------------------------------------------------------------------------
    def settle(self, pose: np.ndarray | None = None) -> np.ndarray:
        """Drop the object at ``pose`` (default the scene's) from 1 mm, let it rest; return its
        resting pose ``(4, 4)`` (world)."""
        T = np.asarray(self.object_pose if pose is None else pose, float).copy()
        T[2, 3] += 0.001
        hand = np.eye(4)
        hand[:3, 3] = FAR
        self._place(hand, T)
        self._run([hand, hand], [self.motion.settle_s], 0.0)
        return self._object_pose()

    def execute(self, grasp: np.ndarray, pre: np.ndarray, start: np.ndarray) -> Execution:
        """Execute world-frame ``grasp (4, 4)`` from its pre-grasp ``pre`` and return to the
        start pose ``start`` (the grasp frame at the arm's ready pose), then the rotation test.
        The object starts at the scene's resting pose, at rest."""
        mo = self.motion
        obj0 = self.object_pose
        self._place(pre, obj0)
        steps = 0

        def approach_check():
            pen, *_ = self._contacts()
            if pen > mo.contact_tol:
                return "collision"
            moved = np.linalg.norm(self._object_pose()[:3, 3] - obj0[:3, 3])
            return "collision" if moved > mo.knock_tol else ""

        why, n = self._run([pre, grasp], [self._segment_s(pre, grasp)], 0.0, approach_check)
        steps += n
        if why:
            return Execution(why, "approach", self._object_pose(), steps)
        why, n = self._run([grasp, grasp], [mo.close_s], 1.0)
        steps += n
        if why:
            return Execution(why, "close", self._object_pose(), steps)
        path = self._retreat_path(grasp, start)
        for name, (a, b) in path:
            why, n = self._run([a, b], [self._segment_s(a, b)], 1.0)
            steps += n
            if why:
                return Execution(why, name, self._object_pose(), steps)
        turns = [se3.rotation_about(np.array([0.0, 0.0, 1.0]), np.array([t]))[0]
                 for t in (np.pi / 2, -np.pi / 2, 0.0)]
        poses = [start]
        for R in turns:
            T = start.copy()
            T[:3, :3] = start[:3, :3] @ R
            poses.append(T)
        why, n = self._run(poses, [mo.rotate_s, 2 * mo.rotate_s, mo.rotate_s], 1.0)
        steps += n
        if why:
            return Execution(why, "rotate", self._object_pose(), steps)
        why, n = self._run([start, start], [mo.hold_s], 1.0)
        steps += n
        if why:
            return Execution(why, "hold", self._object_pose(), steps)
        mujoco.mj_forward(self.sim.model, self.data)
        _, tn, tp, on = self._contacts()
        final = self._object_pose()
        held = tn and tp and not on and final[2, 3] > start[2, 3] - 0.3
        return Execution("success" if held else "slip", "" if held else "end", final, steps)

    def _retreat_path(self, grasp: np.ndarray, start: np.ndarray):
        """Segments ``(name, (from, to))`` from the grasp back to the start pose: up, then (in a
        shelf) out toward the robot, then to the start pose."""
        up = grasp.copy()
        lift = self.motion.lift
        top = next((b for b in self.scene.boxes if b.name == "top"), None)
        if top is not None:  # in a shelf: half the room left above the object
            obj_top = _object_top(self)
            room = (top.centre[2] - top.extents[2] / 2) - obj_top
            lift = max(0.0, min(lift, room / 2))
        up[2, 3] += lift
        segs = [("lift", (grasp, up))]
        if top is not None:
            out = up.copy()
            front = top.centre[0] - top.extents[0] / 2
            out[0, 3] = min(up[0, 3], front - 0.15)
            segs.append(("retreat", (up, out)))
            up = out
        segs.append(("return", (up, start)))
        return segs


def _object_top(ex: Executor) -> float:
    m, d = ex.sim.model, ex.data
    z = -np.inf
    for g in ex.sim.object_geoms:
        did = m.geom_dataid[g]
        v = m.mesh_vert[m.mesh_vertadr[did]:m.mesh_vertadr[did] + m.mesh_vertnum[did]]
        R = d.geom_xmat[g].reshape(3, 3)
        z = max(z, float((v @ R.T + d.geom_xpos[g])[:, 2].max()))
    return z


def _slerp(a: np.ndarray, b: np.ndarray, t: float) -> np.ndarray:
    d = float(np.dot(a, b))
    if d < 0:
        b, d = -b, -d
    if d > 0.9995:
        q = a + t * (b - a)
        return q / np.linalg.norm(q)
    th = np.arccos(d)
    return (np.sin((1 - t) * th) * a + np.sin(t * th) * b) / np.sin(th)


__all__ = ["OUTCOMES", "ExecParams", "Execution", "Executor"]
