"""The environment-collision filter: does the open Panda hand, at a grasp or on its way there
from a pre-grasp stand-off, touch the support?

The hand is :func:`acbins.gripper.gripper_boxes` at full opening (palm and two fingers, the
same boxes the oracle and the physics judge use). The approach path is the hand translated
back along its own approach axis (-z of the grasp frame) from 0 to ``standoff`` metres, tested
at ``path_steps`` evenly spaced poses (spacing ``standoff / (path_steps - 1)``, 1 cm by
default, below every box's smallest extent, so that a support box thicker than that cannot
slip between two tested poses). Boxes are tested against the scene's axis-aligned boxes with
the separating-axis theorem (15 axes per pair), vectorised over grasps, poses and boxes.
Frames: grasps and boxes in the scene's world frame, metres.
"""

from __future__ import annotations

import numpy as np

from acbins.conventions import MAX_OPENING
from acbins.gripper import gripper_boxes

STANDOFF = 0.10  # m: the pre-grasp stand-off along -approach
PATH_STEPS = 11  # poses tested from the grasp back to the stand-off (1 cm apart)
MARGIN = 0.002  # m: boxes closer than this count as touching
CHUNK = 4096  # hand poses per vectorised test (memory: CHUNK x boxes x 15 axes)


def hand_boxes_world(poses: np.ndarray, opening: float = MAX_OPENING):
    """The hand's boxes at grasp ``poses (N, 4, 4)``: centres ``(N, 3, 3)`` (grasp, box, xyz),
    rotations ``(N, 3, 3)`` (shared by the three boxes) and half extents ``(3, 3)``."""
    boxes = gripper_boxes(opening)
    local = np.array([b.centre for b in boxes], float)  # (3, 3)
    half = np.array([b.extents for b in boxes], float) / 2
    R = poses[:, :3, :3]
    centres = np.einsum("nij,bj->nbi", R, local) + poses[:, None, :3, 3]
    return centres, R, half


def obb_aabb_overlap(cA: np.ndarray, RA: np.ndarray, hA: np.ndarray, cB: np.ndarray,
                     hB: np.ndarray, margin: float = MARGIN) -> np.ndarray:
    """Whether oriented boxes A and axis-aligned boxes B overlap (within ``margin``), for every
    pair: ``cA (K, 3)`` centres, ``RA (K, 3, 3)`` rotations (columns are the box axes), ``hA
    (K, 3)`` half extents; ``cB (M, 3)``, ``hB (M, 3)``. Returns bool ``(K, M)``."""
    K, M = len(cA), len(cB)
    if K == 0 or M == 0:
        return np.zeros((K, M), bool)
    a = np.transpose(RA, (0, 2, 1))  # (K, 3 axes, 3)
    e = np.broadcast_to(np.eye(3), (K, 3, 3))
    cross = np.cross(a[:, :, None, :], e[:, None, :, :]).reshape(K, 9, 3)
    axes = np.concatenate([a, e, cross], axis=1)  # (K, 15, 3)
    norm = np.linalg.norm(axes, axis=-1, keepdims=True)
    valid = norm[..., 0] > 1e-9  # a cross product of parallel axes separates nothing
    axes = axes / np.where(norm > 1e-9, norm, 1.0)
    # radii of A along each axis: sum_i hA_i |a_i . L|
    rA = np.einsum("ki,kli->kl", hA, np.abs(np.einsum("kij,klj->kli", a, axes)))  # (K, 15)
    rB = np.abs(axes) @ hB.T  # (K, 15, M): B's axes are the world's
    d = np.abs(np.einsum("kmj,klj->klm", cB[None, :, :] - cA[:, None, :], axes))  # (K, 15, M)
    separated = (d > rA[:, :, None] + rB + margin) & valid[:, :, None]
    return ~separated.any(axis=1)


def path_poses(poses: np.ndarray, standoff: float = STANDOFF,
               steps: int = PATH_STEPS) -> np.ndarray:
    """``(N, steps, 4, 4)``: each grasp moved back along its approach axis by 0 ..
    ``standoff`` metres (the first is the grasp itself, the last the pre-grasp)."""
    s = np.linspace(0.0, standoff, steps) if steps > 1 else np.zeros(1)
    out = np.repeat(np.asarray(poses, float)[:, None], len(s), axis=1)
    out[:, :, :3, 3] -= s[None, :, None] * poses[:, None, :3, 2]
    return out


def pregrasp(poses: np.ndarray, standoff: float = STANDOFF) -> np.ndarray:
    """The pre-grasp poses ``(N, 4, 4)``: the grasps backed off ``standoff`` along -approach."""
    return path_poses(poses, standoff, 2)[:, -1]


def env_collisions(poses: np.ndarray, centres: np.ndarray, half: np.ndarray, *,
                   standoff: float = STANDOFF, steps: int = PATH_STEPS,
                   margin: float = MARGIN) -> np.ndarray:
    """Whether each grasp ``poses (N, 4, 4)`` (world frame) collides with the axis-aligned
    boxes ``centres (M, 3)``, ``half (M, 3)``, at the grasp or anywhere on its approach from
    the stand-off: bool ``(N,)``."""
    poses = np.asarray(poses, float)
    N = len(poses)
    if N == 0 or len(centres) == 0:
        return np.zeros(N, bool)
    P = path_poses(poses, standoff, steps).reshape(-1, 4, 4)  # (N * steps)
    c, R, h = hand_boxes_world(P)
    nb = c.shape[1]
    cA = c.reshape(-1, 3)
    RA = np.repeat(R, nb, axis=0)
    hA = np.tile(h, (len(P), 1))
    hit = np.zeros(len(cA), bool)
    for s in range(0, len(cA), CHUNK):
        hit[s:s + CHUNK] = obb_aabb_overlap(cA[s:s + CHUNK], RA[s:s + CHUNK], hA[s:s + CHUNK],
                                            centres, half, margin).any(axis=1)
    return hit.reshape(N, -1).any(axis=1)


__all__ = [
    "MARGIN",
    "PATH_STEPS",
    "STANDOFF",
    "env_collisions",
    "hand_boxes_world",
    "obb_aabb_overlap",
    "path_poses",
    "pregrasp",
]
