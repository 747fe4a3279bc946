"""The Franka Panda arm: its model in MuJoCo, damped least-squares IK and the reachability test.

The arm is the Panda URDF with its collision meshes that pybullet's data package ships
(``pybullet_data/franka_panda/panda.urdf``, from the ``pybullet`` wheel; Franka's joint limits
and link geometry). Its ``package://`` mesh paths are rewritten to the files' absolute paths,
visual meshes are dropped, and MuJoCo compiles it; the arm's base is put at the scene's
``robot_base`` and the scene's support boxes are added as static geoms.

The grasp frame (Acronym's: +z approach, x closing, origin at the hand's base) is the URDF's
``panda_hand`` frame turned a quarter turn about z (the URDF closes its fingers along y; see
:mod:`acbins.gripper`); a site ``grasp`` carries it.

IK (:meth:`PandaArm.solve`): damped least squares on the ``grasp`` site's 6-D error (position
in metres, rotation as axis-angle in radians), ``dq = J^T (J J^T + lambda^2 I)^-1 e`` with the
step capped, joint limits enforced by clipping after each step; it starts from the given
configuration (the ready pose, then the pre-grasp solution for the grasp). Reachable
(:meth:`PandaArm.reach`): the pre-grasp and the grasp both solved within ``pos_tol`` /
``rot_tol`` inside the joint limits, and at neither configuration does an arm link touch the
support (the hand itself is the environment filter's, :mod:`acbins.pick.envcollide`).
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from acbins.gripper import ROLL_HALF_TURN, Box

READY = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])  # Franka's ready
# more IK starts, tried in turn when one does not converge: reaching forward and low (a shelf),
# reaching forward at mid height, and each with the wrist turned the other way
STARTS = (
    READY,
    np.array([0.0, 0.4, 0.0, -1.9, 0.0, 2.3, 0.785398]),
    np.array([0.0, 0.1, 0.0, -2.2, 0.0, 2.3, 0.785398]),
)
RANDOM_STARTS = 5  # further starts drawn uniformly within the limits (fixed seed: deterministic)
ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_OPEN = 0.04  # m per finger: the open hand
# The grasp frame in panda_link7's frame. MuJoCo fuses the URDF's fixed joints, so the hand
# sits in link7 at the flange (0.107 m along z) turned -45 degrees about z (panda_hand_joint);
# the grasp frame is that hand frame turned a further quarter turn (x and y swap): +45 in all.
GRASP_IN_LINK7_POS = (0.0, 0.0, 0.107)
GRASP_IN_LINK7_QUAT = (np.cos(np.pi / 8), 0.0, 0.0, np.sin(np.pi / 8))
HAND_MESHES = ("hand", "finger")  # the hand's own geoms: left to the environment filter
ENV_GROUP = 4  # contype bit of the support boxes; the arm's geoms carry conaffinity 4


class ArmUnavailable(RuntimeError):
    """The Panda URDF could not be found (the ``pybullet`` package is not installed)."""


def urdf_path() -> Path:
    """``panda.urdf`` of the installed ``pybullet_data`` (the pybullet wheel)."""
    try:
        import pybullet_data
    except ImportError as e:
        raise ArmUnavailable("the Panda URDF comes with pybullet's data package: "
                             "pip install pybullet") from e
    p = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    if not p.is_file():
        raise ArmUnavailable(f"{p}: not found in the installed pybullet_data")
    return p


def _urdf_text(path: Path) -> str:
    """The URDF with absolute mesh paths and visuals dropped (MuJoCo reads no ``package://``)."""
    text = path.read_text()
    text = re.sub(r"package://", str(path.parent) + "/", text)
    # MuJoCo's URDF extension: keep collision geometry only, do not fuse bodies
    ext = ('<mujoco><compiler discardvisual="true" fusestatic="false" '
           'strippath="false" balanceinertia="true"/></mujoco>')
    return text.replace("<robot name=\"panda\">", f"<robot name=\"panda\">{ext}", 1)


@functools.lru_cache(maxsize=1)
def _arm_mjcf() -> str:
    """The arm as MJCF text (compiled once from the URDF, then saved)."""
    import tempfile

    model = mujoco.MjModel.from_xml_string(_urdf_text(urdf_path()))
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "panda.xml"
        mujoco.mj_saveLastXML(str(out), model)
        text = out.read_text()
    # the URDF's root link is welded to the world: put it in a body that the scene can place
    return text.replace("<worldbody>", '<worldbody><body name="panda_base">', 1).replace(
        "</worldbody>", "</body></worldbody>", 1)


@dataclass(frozen=True)
class Reach:
    """The outcome of a reachability test: ``ok``, the joint configurations of the pre-grasp
    and the grasp (7,) each, and why not (``""`` when reachable)."""

    ok: bool
    q_pre: np.ndarray | None = None
    q_grasp: np.ndarray | None = None
    why: str = ""


class PandaArm:
    """The Panda arm standing at ``base (4, 4)`` (world frame) beside support ``boxes``."""

    def __init__(self, base: np.ndarray, boxes: tuple[Box, ...] = (), *,
                 pos_tol: float = 0.003, rot_tol: float = 0.03, iterations: int = 200,
                 damping: float = 0.03, max_step: float = 0.4, penetration: float = 0.001):
        spec = mujoco.MjSpec.from_string(_arm_mjcf())
        spec.option.gravity = [0.0, 0.0, 0.0]
        root = spec.body("panda_base")
        root.pos = np.asarray(base, float)[:3, 3]
        from acbins import se3

        root.quat = se3.quat_from_matrix(np.asarray(base, float)[:3, :3])
        site = spec.body("panda_link7").add_site()
        site.name = "grasp"
        site.pos = list(GRASP_IN_LINK7_POS)
        site.quat = list(GRASP_IN_LINK7_QUAT)
        for g in spec.geoms:
            g.contype, g.conaffinity = 0, ENV_GROUP
        for b in boxes:
            g = spec.worldbody.add_geom()
            g.name = f"env_{b.name}"
            g.type = mujoco.mjtGeom.mjGEOM_BOX
            g.size = np.asarray(b.extents, float) / 2
            g.pos = np.asarray(b.centre, float)
            g.contype, g.conaffinity = ENV_GROUP, 0
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "grasp")
        jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ARM_JOINTS]
        self.qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self.dadr = np.array([m.jnt_dofadr[j] for j in jids])
        self.lower = np.array([m.jnt_range[j, 0] for j in jids])
        self.upper = np.array([m.jnt_range[j, 1] for j in jids])
        self.fingers = [m.jnt_qposadr[j] for j in range(m.njnt)
                        if m.joint(j).name.startswith("panda_finger")]
        self.env_geoms = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"env_{b.name}")
                          for b in boxes}
        hand_mesh = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_MESH, n) for n in HAND_MESHES}
        self.hand_geoms = {g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH
                           and int(m.geom_dataid[g]) in hand_mesh}
        self.pos_tol, self.rot_tol = pos_tol, rot_tol
        self.iterations, self.damping, self.max_step = iterations, damping, max_step
        self.penetration = penetration
        rng = np.random.default_rng(0)
        self.starts = [*STARTS,
                       *(rng.uniform(self.lower, self.upper) for _ in range(RANDOM_STARTS))]

    # -- kinematics ------------------------------------------------------------------------------
    def _set(self, q: np.ndarray) -> None:
        d = self.data
        d.qpos[:] = 0.0
        d.qpos[self.qadr] = q
        for a in self.fingers:
            d.qpos[a] = FINGER_OPEN
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)

    def fk(self, q: np.ndarray) -> np.ndarray:
        """The grasp frame's world pose ``(4, 4)`` at joint configuration ``q (7,)``."""
        self._set(np.asarray(q, float))
        T = np.eye(4)
        T[:3, :3] = self.data.site_xmat[self.site].reshape(3, 3)
        T[:3, 3] = self.data.site_xpos[self.site]
        return T

    def _error(self, target: np.ndarray) -> np.ndarray:
        d = self.data
        R = d.site_xmat[self.site].reshape(3, 3)
        e_pos = target[:3, 3] - d.site_xpos[self.site]
        q_err = np.empty(4)
        q_cur = np.empty(4)
        mujoco.mju_mat2Quat(q_cur, R.ravel())
        q_tgt = np.empty(4)
        mujoco.mju_mat2Quat(q_tgt, np.ascontiguousarray(target[:3, :3]).ravel())
        neg = np.empty(4)
        mujoco.mju_negQuat(neg, q_cur)
        mujoco.mju_mulQuat(q_err, q_tgt, neg)
        e_rot = np.empty(3)
        mujoco.mju_quat2Vel(e_rot, q_err, 1.0)
        return np.concatenate([e_pos, e_rot])

    def solve(self, target: np.ndarray, q0: np.ndarray = READY) -> tuple[np.ndarray, bool]:
        """Damped least-squares IK of the grasp frame to ``target (4, 4)`` (world) from ``q0``:
        ``(q (7,), converged)``; ``q`` stays inside the joint limits."""
        target = np.asarray(target, float)
        q = np.clip(np.asarray(q0, float).copy(), self.lower, self.upper)
        m, d = self.model, self.data
        jp = np.zeros((3, m.nv))
        jr = np.zeros((3, m.nv))
        lam2 = self.damping ** 2
        for _ in range(self.iterations):
            self._set(q)
            e = self._error(target)
            if self._close(e):
                return q, True
            mujoco.mj_jacSite(m, d, jp, jr, self.site)
            J = np.vstack([jp[:, self.dadr], jr[:, self.dadr]])
            dq = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), e)
            n = np.linalg.norm(dq)
            if n > self.max_step:
                dq *= self.max_step / n
            q = np.clip(q + dq, self.lower, self.upper)
        self._set(q)
        return q, self._close(self._error(target))

    def _close(self, e: np.ndarray) -> bool:
        return bool(np.linalg.norm(e[:3]) < self.pos_tol and np.linalg.norm(e[3:]) < self.rot_tol)

    def collides(self, q: np.ndarray) -> bool:
        """Whether an arm link penetrates a support box by more than ``penetration`` at ``q``
        (the hand and fingers are left to the environment filter)."""
        self._set(np.asarray(q, float))
        mujoco.mj_collision(self.model, self.data)
        d = self.data
        for k in range(d.ncon):
            c = d.contact[k]
            g1, g2 = int(c.geom1), int(c.geom2)
            env = g1 in self.env_geoms or g2 in self.env_geoms
            if not env or c.dist > -self.penetration:
                continue
            other = g2 if g1 in self.env_geoms else g1
            if other not in self.hand_geoms:
                return True
        return False

    def reach(self, grasp: np.ndarray, pre: np.ndarray) -> Reach:
        """Whether the arm reaches the pre-grasp ``pre (4, 4)`` and then the ``grasp (4, 4)``
        (world frame; see the module docstring), with both configurations. The IK starts
        from :data:`STARTS` and :data:`RANDOM_STARTS` more in turn; the grasp rolled a half
        turn about its approach (the same grasp: the hand is symmetric) is tried as well."""
        why = "pre-grasp out of reach"
        for flip in (np.eye(4), ROLL_HALF_TURN):
            g, p = grasp @ flip, pre @ flip
            for q_start in self.starts:
                q_pre, ok = self.solve(p, q_start)
                if not ok:
                    continue
                if self.collides(q_pre):
                    why = "arm collides at the pre-grasp"
                    continue
                q_g, ok = self.solve(g, q_pre)
                if not ok:
                    why = "grasp out of reach"
                    continue
                if self.collides(q_g):
                    why = "arm collides at the grasp"
                    continue
                return Reach(True, q_pre, q_g)
        return Reach(False, why=why)


__all__ = ["READY", "ArmUnavailable", "PandaArm", "Reach", "urdf_path"]
