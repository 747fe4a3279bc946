"""The MuJoCo scene of the physics judge: a free-floating Panda hand and one free object.

Frames and units: the world frame is the object frame of :mod:`acbins.conventions` (the mesh
after ``object/scale``), metres, kilograms, seconds. Gravity in the model is zero: the
protocol (:mod:`acbins.sim.protocol`) applies the object's weight itself, as an external force
at its centre of mass along the object frame's -z, only after the fingers have closed.

The hand
--------
A free body of the Franka Hand's mass, welded (a stiff equality constraint) to a mocap body
that carries the commanded pose: the hand follows the commanded motion with a real velocity,
so that friction at the pads acts on the velocity relative to the fingers (a mocap body itself
has none). It carries the palm box and two finger bodies, each on a slide joint along the grasp
frame's x. The collision boxes are :func:`acbins.gripper.gripper_boxes` at full opening,
the same boxes the oracle tests (one definition). Joint ``q`` = how far that finger has moved
inward from full opening, ``[0, MAX_OPENING / 2]``. The fingers are coupled (equal travel), as
the Panda's fingers are by their mechanism, and each is driven by a motor of constant force
``finger_force`` (the Franka Hand's continuous grasping force, 70 N in Franka's datasheet) with
viscous joint damping that limits the free closing speed to ``finger_speed``: the fingers close
until they meet the object, then squeeze it with ``finger_force``.

The object
----------
A free body with one convex mesh geom per piece of :mod:`acbins.sim.decompose`, its mass,
centre of mass and inertia given explicitly (from the Acronym file where present, else from the
mesh at ``density``), so that overlapping pieces do not count twice. Hand and object collide
with each other only (the hand's own boxes never collide among themselves).

Contacts: friction ``friction`` (Acronym's 1.0) on every geom, elliptic cones, ``condim`` 4
(sliding plus torsional friction: a finger pad is a patch, not a point; the torsional
coefficient is ``friction`` x the pad's half width). The contact time constant is two
time steps (``solref`` 0.004 s; MuJoCo's default 0.02 s lets a 13 g object squeezed with 70 N
sink centimetres into the fingers); the impedance is MuJoCo's default (see ``CONTACT_SOLIMP``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from acbins.conventions import MAX_OPENING
from acbins.gripper import PAD_WIDTH, gripper_boxes

HAND_GROUP, OBJECT_GROUP = 1, 2  # contype/conaffinity bits: the hand meets only the object
# Contact impedance: MuJoCo's default (0.9 -> 0.95 within 1 mm). Its time constant is lowered
# to two steps (SceneParams.solref_timeconst; MuJoCo's default 0.02 s lets 70 N fingers sink
# centimetres into a 13 g object). Once chosen on the Acronym mug among this and two stiffer
# settings; re-chosen leave-one-out on the mug and the table (issue 22, docs/physics/table.md):
# chosen on the mug (this one) it scores 0.758 on the table; chosen on the table (0.99 ->
# 0.999) it scores 0.692 on the mug. It stays MuJoCo's default.
CONTACT_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
# The hand's own constraints (weld to the target, finger coupling, finger limits): stiff, so
# that the hand follows its commanded motion and the fingers stop at their range.
SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)


@dataclass(frozen=True)
class SceneParams:
    """Physical parameters of the scene (SI units); the defaults and where they come from are
    in the module docstring."""

    timestep: float = 0.002
    finger_force: float = 70.0  # N per finger: Franka Hand datasheet, continuous force
    finger_speed: float = 0.2  # m/s, free closing speed (sim choice: the real hand is slower)
    finger_mass: float = 0.05  # kg per finger (sim choice)
    hand_mass: float = 0.73  # kg: Franka Hand datasheet (the hand without fingers' load)
    friction: float = 1.0  # Acronym's object/friction
    density: float = 150.0  # kg/m^3, Acronym's object/density (used when no mass is given)
    solref_timeconst: float = 0.004  # s: 2 time steps, MuJoCo's stiffest stable setting
    condim: int = 4
    contact_solimp: tuple[float, float, float, float, float] = CONTACT_SOLIMP
    max_hull_vertices: int = 0  # 0: every hull vertex (MuJoCo may cap a hull at fewer)


@dataclass(frozen=True)
class MassProperties:
    """Mass (kg), centre of mass (3,) and inertia tensor (3, 3) about the centre of mass, in the
    object frame."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Scene:
    """A compiled scene and the indices the protocol needs."""

    model: mujoco.MjModel
    params: SceneParams
    object_body: int
    hand_qpos: int  # address of the hand's free joint in qpos
    object_qpos: int  # address of the object's free joint in qpos (7: pos, quat w x y z)
    object_qvel: int
    finger_qpos: tuple[int, int]
    hand_geoms: tuple[int, ...]  # palm, finger -x, finger +x
    object_geoms: tuple[int, ...]
    mass: MassProperties
    # where the object body's frame sits, in the object frame (zeros: the object frame itself;
    # ``build_scene(centre_body=True)``: the centre of mass). The free joint's qpos is the pose
    # of that frame, so an object-frame pose T is ``qpos = T @ origin``, rotation unchanged.
    object_origin: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def object_qpos_of(self, pose: np.ndarray) -> np.ndarray:
        """The object's free-joint qpos ``(..., 7)`` (position, quaternion w x y z) for
        object-frame poses ``(..., 4, 4)`` in the world."""
        from acbins import se3

        pose = np.asarray(pose, float)
        pos = pose[..., :3, 3] + pose[..., :3, :3] @ self.object_origin
        return np.concatenate([pos, se3.quat_from_matrix(pose[..., :3, :3])], axis=-1)


def _box_geom(body, box, params: SceneParams, name: str) -> None:
    g = body.add_geom()
    g.name = name
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.size = np.asarray(box.extents) / 2
    g.pos = np.asarray(box.centre)
    _contact(g, params, HAND_GROUP, OBJECT_GROUP)
    g.density = 0.0


def _contact(g, params: SceneParams, contype: int, conaffinity: int) -> None:
    g.contype = contype
    g.conaffinity = conaffinity
    g.condim = params.condim
    g.friction = [params.friction, params.friction * PAD_WIDTH / 2, 0.0]
    g.solref = [params.solref_timeconst, 1.0]
    g.solimp = list(params.contact_solimp)


def build_scene(
    pieces: tuple[tuple[np.ndarray, np.ndarray], ...],
    mass: MassProperties,
    params: SceneParams = SceneParams(),
    *,
    centre_body: bool = False,
    extend: Callable[[mujoco.MjSpec], None] | None = None,
) -> Scene:
    """Compile the scene for an object given as convex ``pieces`` (vertices, faces; object
    frame, metres) with mass properties ``mass``. The hand's mocap pose and the object's free
    joint are set per grasp by the protocol. ``extend(spec)``, when given, is called just
    before compiling, to add geometry (``acbins pick`` adds its table or shelf).

    ``centre_body=True`` puts the object body's frame at its centre of mass (the pieces are
    shifted by ``-com``; :attr:`Scene.object_origin` records it). The judge uses it: an
    Acronym mesh can lie metres from its own origin (the Table fixture's centre of mass is
    3 m away), and a free joint whose frame is that far from the mass couples translation and
    rotation by ``m r^2`` (about 1000 times the table's own inertia), and makes the joint's
    linear velocity (that of the frame origin) 3 m/s per rad/s of spin."""
    spec = mujoco.MjSpec()
    spec.modelname = "acbins_shake_test"
    opt = spec.option
    opt.timestep = params.timestep
    opt.gravity = [0.0, 0.0, 0.0]
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # MuJoCo resets a diverging simulation to its initial state by default: a blow-up then
    # looks like a finite (and wrong) trajectory. Off, it stays NaN and is seen as unstable.
    opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)

    target = spec.worldbody.add_body()
    target.name = "target"
    target.mocap = True
    hand = spec.worldbody.add_body()
    hand.name = "hand"
    hand.add_freejoint()
    hand.explicitinertial = True
    hand.mass = params.hand_mass
    hand.ipos = [0.0, 0.0, 0.03]
    hand.inertia = [2e-3, 1e-3, 2e-3]
    weld = spec.add_equality()
    weld.type = mujoco.mjtEq.mjEQ_WELD
    weld.objtype = mujoco.mjtObj.mjOBJ_BODY
    weld.name1, weld.name2 = "hand", "target"
    weld.data = _eq_data([0.0] * 6 + [1.0, 0.0, 0.0, 0.0, 1.0])  # anchor, relpos, quat, scale
    weld.solref = [params.solref_timeconst, 1.0]
    weld.solimp = list(SOLIMP)
    palm, fneg, fpos = gripper_boxes(MAX_OPENING)
    _box_geom(hand, palm, params, "palm")
    travel = MAX_OPENING / 2
    damping = params.finger_force / params.finger_speed
    fingers = []
    for box, sign, name in ((fneg, 1.0, "finger_neg_x"), (fpos, -1.0, "finger_pos_x")):
        f = hand.add_body()
        f.name = name
        f.explicitinertial = True
        f.mass = params.finger_mass
        f.ipos = np.asarray(box.centre)
        f.inertia = [1e-5, 1e-5, 1e-5]
        j = f.add_joint()
        j.name = f"{name}_joint"
        j.type = mujoco.mjtJoint.mjJNT_SLIDE
        j.axis = [sign, 0.0, 0.0]  # +q moves the finger inward, towards the other one
        j.range = [0.0, travel]
        j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        j.damping = [damping, 0.0, 0.0]  # MuJoCo 4: a vector, its first entry linear
        j.solref_limit = [params.solref_timeconst, 1.0]
        j.solimp_limit = list(SOLIMP)
        _box_geom(f, box, params, f"{name}_geom")
        a = spec.add_actuator()
        a.name = f"{name}_motor"
        a.target = j.name
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_motor()
        a.ctrlrange = [0.0, 1.0]
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.gear = [params.finger_force, 0, 0, 0, 0, 0]
        fingers.append(j.name)
    eq = spec.add_equality()
    eq.type = mujoco.mjtEq.mjEQ_JOINT
    eq.name1, eq.name2 = fingers
    eq.data = _eq_data([0.0, 1.0])  # polynomial q1 = 0 + 1 * q2
    eq.solref = [params.solref_timeconst, 1.0]
    eq.solimp = list(SOLIMP)

    obj = spec.worldbody.add_body()
    obj.name = "object"
    obj.add_freejoint()
    obj.explicitinertial = True
    obj.mass = float(mass.mass)
    origin = np.asarray(mass.com, float) if centre_body else np.zeros(3)
    obj.ipos = np.asarray(mass.com, float) - origin
    obj.fullinertia = _full_inertia(mass.inertia)
    for k, (v, f) in enumerate(pieces):
        m = spec.add_mesh()
        m.name = f"piece{k}"
        m.uservert = (np.asarray(v, np.float64) - origin).astype(np.float32).ravel()
        m.userface = np.asarray(f, np.int32).ravel()
        # inertia is given explicitly above; "shell" never fails on a thin or flat piece
        m.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        if params.max_hull_vertices:
            m.maxhullvert = params.max_hull_vertices
        g = obj.add_geom()
        g.name = f"piece{k}"
        g.type = mujoco.mjtGeom.mjGEOM_MESH
        g.meshname = m.name
        g.density = 0.0
        _contact(g, params, OBJECT_GROUP, HAND_GROUP)
    if extend is not None:
        extend(spec)
    model = spec.compile()
    gid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
    jid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)  # noqa: E731
    ob = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    free = int(model.body_jntadr[ob])
    return Scene(
        model=model,
        params=params,
        object_body=ob,
        hand_qpos=int(model.jnt_qposadr[model.body_jntadr[
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "hand")]]),
        object_qpos=int(model.jnt_qposadr[free]),
        object_qvel=int(model.jnt_dofadr[free]),
        finger_qpos=tuple(int(model.jnt_qposadr[jid(n)]) for n in fingers),
        hand_geoms=(gid("palm"), gid("finger_neg_x_geom"), gid("finger_pos_x_geom")),
        object_geoms=tuple(gid(f"piece{k}") for k in range(len(pieces))),
        mass=mass,
        object_origin=origin,
    )


def _eq_data(values: list[float]) -> np.ndarray:
    out = np.zeros(mujoco.mjNEQDATA)
    out[: len(values)] = values
    return out


def _full_inertia(inertia: np.ndarray) -> list[float]:
    j = np.asarray(inertia, float)
    j = (j + j.T) / 2
    # MuJoCo's fullinertia order: ixx, iyy, izz, ixy, ixz, iyz
    return [j[0, 0], j[1, 1], j[2, 2], j[0, 1], j[0, 2], j[1, 2]]


def mass_properties(
    mesh_volume: float | None,
    mesh_com: np.ndarray,
    mesh_inertia_unit: np.ndarray,
    density: float,
    given: dict | None = None,
) -> MassProperties:
    """The object's mass properties: ``given`` (Acronym's ``object/mass``, ``object/com``,
    ``object/inertia``, all three present and finite, mass > 0) where available, else the
    mesh's volume, centre of mass and unit-density inertia tensor scaled by ``density``."""
    g = given or {}
    try:
        m, c, inertia = (np.asarray(g[k], float) for k in ("mass", "com", "inertia"))
        if m.size == 1 and float(m) > 0 and c.shape == (3,) and inertia.shape == (3, 3) and (
            np.isfinite(c).all() and np.isfinite(inertia).all()
        ):
            return MassProperties(float(m), c, _valid_inertia(inertia, float(m)))
    except (KeyError, TypeError, ValueError):
        pass
    if mesh_volume is None or not mesh_volume > 0:
        raise ValueError("the object has no positive volume and the file gives no mass")
    mass = float(density * mesh_volume)
    return MassProperties(mass, np.asarray(mesh_com, float),
                          _valid_inertia(np.asarray(mesh_inertia_unit) * density, mass))


def _valid_inertia(inertia: np.ndarray, mass: float) -> np.ndarray:
    """A symmetric positive-definite inertia; a degenerate one (a flat or unclosed mesh) is
    lifted to that of a 1 cm sphere of the same mass so that the object can be simulated."""
    inertia = (inertia + inertia.T) / 2
    floor = 0.4 * mass * 0.01**2
    w, v = np.linalg.eigh(inertia)
    w = np.maximum(w, floor)
    # MuJoCo requires the triangle inequality on the principal moments
    return (v * w) @ v.T
