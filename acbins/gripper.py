"""The Franka Panda gripper: control points, a box collision model and the closing region.

Everything here is in the grasp frame of :mod:`acbins.conventions` (Acronym's): origin at the
gripper base, +z the approach direction, x the closing direction, the point between the
fingertips at ``FINGERTIP_OFFSET`` = 0.1034 m along +z. Units are metres.

Where the numbers come from
---------------------------
The Franka description (``frankaemika/franka_ros``, ``franka_description/robots/common/
franka_hand.xacro``) puts the finger joints 0.0584 m above the hand base, the TCP at 0.1034 m,
and gives each finger's rubber pad as a box 17.5 mm wide, 15.2 mm thick (along the closing
direction) and 18.5 mm long, whose inner face is at the finger joint's opening (0.04 m each at
full opening, so the pads are 0.08 m apart) and which ends 0.1129 m above the base. That file
closes the fingers along its y axis; Acronym's grasp frame closes along x, so its x and y swap
here. Acronym's ``create_gripper_marker`` (``NVlabs/acronym``, ``acronym_tools/acronym.py``)
draws the palm at z = 0.066 m and the fingers at x = +-0.041 m from z = 0.066 m to
z = 0.11217 m; we take the palm height and the fingertip end from it.

The palm box, 0.204 m across the closing direction and 0.0632 m deep, is the bounding box of
the Panda hand mesh (``hand.stl`` of ``franka_description``, used by Acronym and 6-DOF
GraspNet) as quoted by the project brief; the mesh itself is binary and was not re-measured
here. The finger box is 0.02 m wide (the pad and the finger's diagonal web are 17.5 mm wide
in ``franka_hand.xacro``) and 0.02 m thick, a compromise between the pad's 15.2 mm and the
~25 mm the web and screw mount reach outward near the finger's root, next to the palm.
"""

from __future__ import annotations

from dataclasses import dataclass

import fcl
import numpy as np
import trimesh

from acbins import se3
from acbins.conventions import CONTROL_POINTS, MAX_OPENING

# --- dimensions (grasp frame, m); sources in the module docstring ------------------------------
HAND_WIDTH = 0.204  # along x (closing): Panda hand mesh bounds
HAND_DEPTH = 0.0632  # along y: Panda hand mesh bounds
HAND_HEIGHT = 0.066  # along z from the base: Acronym's gripper marker (6.59999996e-02)
FINGER_THICKNESS = 0.02  # along x, outward from the pad face: between pad (15.2) and web (~25)
FINGER_WIDTH = 0.02  # along y: franka_hand.xacro pad and web (17.5 mm), rounded up
FINGER_TIP_Z = 0.11217  # where the fingers end along z: Acronym's gripper marker (1.12169998e-01)
PAD_WIDTH = 0.0175  # along y: franka_hand.xacro rubber tip
PAD_LENGTH = 0.0185  # along z, ending at the fingertip: franka_hand.xacro rubber tip

# Half-turn about the approach axis: swaps the two fingers and leaves the gripper's shape alone.
ROLL_HALF_TURN = np.diag([-1.0, -1.0, 1.0, 1.0])
# The 6 control points of the rolled gripper, in the original grasp frame (the fingers swap).
_SYMMETRIC_ORDER = np.array([0, 1, 3, 2, 5, 4])


def _check_opening(opening: float) -> float:
    opening = float(opening)
    if not (np.isfinite(opening) and 0.0 < opening <= MAX_OPENING):
        raise ValueError(f"opening must be in (0, {MAX_OPENING}] m, got {opening}")
    return opening


# --- control points ------------------------------------------------------------------------------
def control_points(poses: np.ndarray) -> np.ndarray:
    """6-DOF GraspNet's 6 control points of grasps ``poses (..., 4, 4)``, in the frame the poses
    are given in (object or camera), metres: ``(..., 6, 3)``."""
    return se3.transform_points(np.asarray(poses, dtype=np.float64), CONTROL_POINTS)


def symmetric_poses(poses: np.ndarray) -> np.ndarray:
    """The same grasps with the fingers swapped: ``poses`` rolled 180 degrees about their own
    approach axis, ``(..., 4, 4)``. The gripper is symmetric, so these are physically the same
    grasps."""
    return np.asarray(poses, dtype=np.float64) @ ROLL_HALF_TURN


def symmetric_control_points(poses: np.ndarray) -> np.ndarray:
    """Control points ``(..., 6, 3)`` of :func:`symmetric_poses` (the two fingers' points
    swapped), in the frame of the poses. 6-DOF GraspNet takes the smaller of the two losses."""
    return control_points(poses)[..., _SYMMETRIC_ORDER, :]


# --- collision model -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Box:
    """An axis-aligned box of the gripper in the grasp frame: ``centre`` and full ``extents``
    (x, y, z), metres."""

    name: str
    centre: tuple[float, float, float]
    extents: tuple[float, float, float]

    @property
    def lower(self) -> np.ndarray:
        return np.asarray(self.centre) - np.asarray(self.extents) / 2

    @property
    def upper(self) -> np.ndarray:
        return np.asarray(self.centre) + np.asarray(self.extents) / 2

    @property
    def transform(self) -> np.ndarray:
        """The box's pose in the grasp frame (a pure translation), ``(4, 4)``."""
        T = np.eye(4)
        T[:3, 3] = self.centre
        return T


def gripper_boxes(opening: float = MAX_OPENING) -> tuple[Box, Box, Box]:
    """The open Panda hand as three boxes in the grasp frame: the palm, then the finger on the
    -x side and the finger on the +x side, their pads ``opening`` metres apart."""
    opening = _check_opening(opening)
    finger_len = FINGER_TIP_Z - HAND_HEIGHT
    fz = HAND_HEIGHT + finger_len / 2
    fx = opening / 2 + FINGER_THICKNESS / 2
    finger = (FINGER_THICKNESS, FINGER_WIDTH, finger_len)
    return (
        Box("hand", (0.0, 0.0, HAND_HEIGHT / 2), (HAND_WIDTH, HAND_DEPTH, HAND_HEIGHT)),
        Box("finger_neg_x", (-fx, 0.0, fz), finger),
        Box("finger_pos_x", (fx, 0.0, fz), finger),
    )


def fcl_gripper(opening: float = MAX_OPENING) -> list[fcl.CollisionObject]:
    """python-fcl objects of :func:`gripper_boxes`, placed in the grasp frame (a grasp's pose
    ``T`` puts them in the object frame: ``T @ box.transform``)."""
    return [
        fcl.CollisionObject(fcl.Box(*b.extents), fcl.Transform(np.asarray(b.centre, float)))
        for b in gripper_boxes(opening)
    ]


def gripper_mesh(opening: float = MAX_OPENING, pose: np.ndarray | None = None) -> trimesh.Trimesh:
    """The same boxes as one trimesh (for drawing and tests), in the grasp frame, or in the
    frame of ``pose (4, 4)`` when it is given."""
    parts = [trimesh.creation.box(b.extents, b.transform) for b in gripper_boxes(opening)]
    mesh = trimesh.util.concatenate(parts)
    if pose is not None:
        mesh.apply_transform(np.asarray(pose, dtype=np.float64))
    return mesh


# --- closing region ------------------------------------------------------------------------------
def closing_region(opening: float = MAX_OPENING) -> tuple[np.ndarray, np.ndarray]:
    """Bounds ``(lower (3,), upper (3,))`` in the grasp frame of the box the finger pads sweep
    when they close: x between the pads, y over the pad width, z over the pad length ending at
    the fingertip. ``FINGERTIP_OFFSET`` lies inside it."""
    opening = _check_opening(opening)
    lower = np.array([-opening / 2, -PAD_WIDTH / 2, FINGER_TIP_Z - PAD_LENGTH])
    upper = np.array([opening / 2, PAD_WIDTH / 2, FINGER_TIP_Z])
    return lower, upper


def in_closing_region(points: np.ndarray, opening: float = MAX_OPENING) -> np.ndarray:
    """Whether grasp-frame ``points (..., 3)`` lie in :func:`closing_region` (bounds
    included): bool ``(...)``."""
    lower, upper = closing_region(opening)
    p = np.asarray(points, dtype=np.float64)
    return np.all((p >= lower) & (p <= upper), axis=-1)


def pad_samples(n_y: int = 5, n_z: int = 5) -> np.ndarray:
    """``(n_y * n_z, 2)`` sample offsets ``(y, z)`` over a finger pad in the grasp frame: cell
    centres of an ``n_y`` x ``n_z`` grid over the pad, the one nearest the pad centre first (so
    that ties between equally near contacts go to the middle of the pad)."""
    if n_y < 1 or n_z < 1:
        raise ValueError(f"need at least one pad sample per axis, got {n_y} x {n_z}")
    y = ((np.arange(n_y) + 0.5) / n_y - 0.5) * PAD_WIDTH
    z = FINGER_TIP_Z - PAD_LENGTH + (np.arange(n_z) + 0.5) / n_z * PAD_LENGTH
    yy, zz = np.meshgrid(y, z, indexing="ij")
    yz = np.stack([yy.ravel(), zz.ravel()], axis=-1)
    centre = np.array([0.0, FINGER_TIP_Z - PAD_LENGTH / 2])
    order = np.argsort(np.linalg.norm(yz - centre, axis=-1), kind="stable")
    return yz[order]
