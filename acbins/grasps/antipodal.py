"""Grasp candidates for a parallel-jaw gripper: antipodal samples, their perturbations, and
random poses near the surface.

All poses are ``(G, 4, 4)`` float64 in the object frame (metres), in the Acronym grasp frame of
:mod:`acbins.conventions`: origin at the gripper base, +z approach, x closing, the point between
the fingertips ``FINGERTIP_OFFSET`` along +z. Nothing here says whether a grasp works; the oracle
labels every candidate. Every function draws from the ``numpy.random.Generator`` it is given, so
a seeded generator gives the same candidates (embree's ray casts are deterministic).

Antipodal sampling, as Acronym (Eppner et al., ICRA 2021) names its sampler: a surface point, a
ray into the object inside a cone about the inward normal, the opposite surface where the ray
leaves, the closing axis along that pair, a random roll about it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh

from acbins.conventions import FINGERTIP_OFFSET, MAX_OPENING
from acbins.gripper import FINGER_TIP_Z, PAD_LENGTH
from acbins.se3 import random_rotations, rotation_about

# A screen: given poses (k, 4, 4), which to keep, bool (k,). For example "the open gripper
# does not collide with the object"; it never labels anything.
Screen = Callable[[np.ndarray], np.ndarray]

# Codes of Candidates.source
ANTIPODAL, PERTURBED, RANDOM = 0, 1, 2
SOURCE_NAMES = ("antipodal", "perturbed", "random")

# The contact midpoint sits this far (m) behind the fingertip centre, drawn uniformly: anywhere
# over the finger pads of acbins.gripper (the last PAD_LENGTH of the fingers, which end at
# FINGER_TIP_Z), from 1 mm short of the fingertip to the pad's inner end.
DEFAULT_DEPTH = (
    FINGERTIP_OFFSET - FINGER_TIP_Z + 0.001,
    FINGERTIP_OFFSET - FINGER_TIP_Z + PAD_LENGTH,
)
_RAY_OFFSET = 1e-5  # m: start rays just inside the surface so they do not hit their own face
_MIN_WIDTH = 1e-3  # m: a thinner "pair" is a ray that grazed its own neighbourhood
_MAX_BATCH = 50_000  # surface samples per round: bounds memory and the screen's batch


@dataclass(frozen=True)
class CandidateMix:
    """Fractions of antipodal, perturbed and random candidates (normalised when used).

    The default aims at Acronym's typical 40-80% success per object (its two example files:
    64.5% and 78.0%). Measured with acbins' oracle on the built-in objects, collision-screened
    antipodal grasps succeed ~90-100% of the time, their perturbations ~15-65% (depending on
    the shape) and random poses a few %; 0.45 / 0.35 / 0.20 gives ~50-70%.
    """

    antipodal: float = 0.45
    perturbed: float = 0.35
    random: float = 0.20

    def counts(self, n: int) -> tuple[int, int, int]:
        """Integer counts summing to ``n`` (largest-remainder rounding, ties to the first kind)."""
        w = np.array([self.antipodal, self.perturbed, self.random], dtype=np.float64)
        if (w < 0).any() or w.sum() <= 0:
            raise ValueError(f"mix fractions must be >= 0 and not all zero, got {self}")
        exact = n * w / w.sum()
        counts = np.floor(exact).astype(int)
        counts[np.argsort(-(exact - counts), kind="stable")[: n - counts.sum()]] += 1
        return int(counts[0]), int(counts[1]), int(counts[2])


@dataclass(frozen=True)
class Candidates:
    """Grasp candidates: ``poses (G, 4, 4)`` in the object frame (m) and ``source (G,)`` uint8,
    one of :data:`ANTIPODAL`, :data:`PERTURBED`, :data:`RANDOM`."""

    poses: np.ndarray
    source: np.ndarray

    def __len__(self) -> int:
        return len(self.poses)


def sample_surface(
    mesh: trimesh.Trimesh, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points uniform by area on the surface and their (face) outward normals, ``(n, 3)``
    each, in the mesh frame."""
    areas = mesh.area_faces
    face = rng.choice(len(areas), size=n, p=areas / areas.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)  # uniform barycentric coordinates on a triangle
    bary = np.stack([1.0 - s, s * (1.0 - r2), s * r2], axis=-1)
    points = np.einsum("nk,nkj->nj", bary, mesh.triangles[face])
    return points, mesh.face_normals[face]


def antipodal_grasps(
    mesh: trimesh.Trimesh,
    n: int,
    rng: np.random.Generator,
    *,
    max_width: float = MAX_OPENING,
    cone: float = 0.25,
    exit_cone: float = 0.6,
    depth: tuple[float, float] = DEFAULT_DEPTH,
    rolls: int = 1,
    screen: Screen | None = None,
    max_rounds: int = 8,
) -> tuple[np.ndarray, np.ndarray]:
    """Up to ``n`` antipodal grasps on ``mesh`` (object frame, m): poses ``(k, 4, 4)`` and their
    contact pairs ``(k, 2, 3)``; ``k < n`` only where the mesh offers too few pairs narrower
    than ``max_width`` (none at all for an object wider than the gripper everywhere).

    Each ray starts at a surface point and goes into the object within ``cone`` radians of the
    inward normal; where it leaves is the second contact, kept if the surface there faces
    within ``exit_cone`` radians of the ray (so a ray that cuts a corner is no pair). x runs
    along the pair, z is perpendicular to it at a uniform random roll, and the base is placed
    so the pair's midpoint lies ``U(depth)`` behind the fingertip centre.

    With a ``screen`` (say, "the open gripper is collision-free"), each pair gets ``rolls``
    random rolls (each with its own depth) and keeps the first one the screen passes; a pair
    none passes is dropped. So no candidate is spent on a gripper that goes through the object;
    the oracle still labels whatever comes out.
    """
    if rolls < 1:
        raise ValueError(f"rolls must be >= 1, got {rolls}")
    poses, contacts = [], []
    found = 0
    # pairs per surface sample and screened grasps per pair, re-estimated each round, so that
    # objects with small graspable parts get larger batches rather than more rounds
    pair_rate, pass_rate = 0.5, 1.0
    for _ in range(max_rounds):
        if found >= n:
            break
        need = n - found
        want = int(np.ceil(1.3 * need / pass_rate))  # pairs to try this round
        batch = int(np.clip(want / pair_rate, 64, _MAX_BATCH))
        p, normal = sample_surface(mesh, batch, rng)
        d = _cone_directions(-normal, cone, rng)
        locations, ray, tri = mesh.ray.intersects_location(
            p + _RAY_OFFSET * d, d, multiple_hits=False
        )
        q = np.full_like(p, np.nan)
        q[ray] = locations
        facing = np.zeros(len(p))
        facing[ray] = np.einsum("ni,ni->n", mesh.face_normals[tri], d[ray])
        width = np.linalg.norm(q - p, axis=1)
        keep = np.flatnonzero(
            np.isfinite(width)
            & (width > _MIN_WIDTH)
            & (width < max_width)
            & (facing >= np.cos(exit_cone))
        )
        pair_rate = max(len(keep), 1) / batch
        keep = keep[: need if screen is None else want]  # the screen is the costly part
        k = len(keep)
        if k == 0:
            continue
        r = rolls if screen is not None else 1
        roll = rng.uniform(0.0, 2 * np.pi, (k, r))
        behind = rng.uniform(depth[0], depth[1], (k, r))
        mid = 0.5 * (p[keep] + q[keep])
        T = grasp_from_contacts(
            np.repeat(mid, r, axis=0), np.repeat(d[keep], r, axis=0),
            roll.ravel(), FINGERTIP_OFFSET - behind.ravel(),
        ).reshape(k, r, 4, 4)
        pair = np.stack([p[keep], q[keep]], axis=1)
        if screen is None:
            T = T[:, 0]
        else:
            ok = np.asarray(screen(T.reshape(-1, 4, 4)), dtype=bool).reshape(k, r)
            has = ok.any(axis=1)
            T, pair = T[has, np.argmax(ok, axis=1)[has]], pair[has]
            pass_rate = max(len(T), 1) / k
        poses.append(T[:need])
        contacts.append(pair[:need])
        found += len(poses[-1])
    if not poses:
        return np.zeros((0, 4, 4)), np.zeros((0, 2, 3))
    return np.concatenate(poses), np.concatenate(contacts)


def grasp_from_contacts(
    midpoint: np.ndarray, closing: np.ndarray, roll: np.ndarray, depth: np.ndarray
) -> np.ndarray:
    """Poses ``(k, 4, 4)`` whose x is the unit ``closing (k, 3)``, whose z is perpendicular to it
    at angle ``roll (k,)`` (rad) about x, and whose base lies ``depth (k,)`` (m) behind
    ``midpoint (k, 3)`` along z (object frame)."""
    x = closing / np.linalg.norm(closing, axis=1, keepdims=True)
    u, v = _perpendicular_basis(x)
    z = np.cos(roll)[:, None] * u + np.sin(roll)[:, None] * v
    y = np.cross(z, x)  # right-handed: x cross y = z
    T = np.zeros((len(x), 4, 4))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = x, y, z
    T[:, :3, 3] = midpoint - depth[:, None] * z
    T[:, 3, 3] = 1.0
    return T


def perturb_grasps(
    poses: np.ndarray,
    n: int,
    rng: np.random.Generator,
    *,
    translation: float = 0.01,
    rotation: float = 0.35,
) -> np.ndarray:
    """``n`` perturbations ``(n, 4, 4)`` of grasps drawn with replacement from ``poses``
    (object frame): a rotation about a uniform random axis through the fingertip centre by
    ``|N(0, rotation)|`` rad, then a translation ``N(0, translation^2 I)`` m.

    The defaults (1 cm per axis, 0.35 rad) are near-misses of the kind 6-DOF GraspNet uses as
    hard negatives (up to 3 cm and ~0.6 rad); some still succeed, most do not.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if len(poses) == 0:
        raise ValueError("cannot perturb an empty set of grasps")
    base = poses[rng.integers(0, len(poses), n)]
    axis = rng.standard_normal((n, 3))
    angle = np.abs(rng.normal(0.0, rotation, n))
    R = rotation_about(axis, angle)
    tip = base[:, :3, 3] + FINGERTIP_OFFSET * base[:, :3, 2]
    out = base.copy()
    out[:, :3, :3] = R @ base[:, :3, :3]
    new_tip = tip + rng.normal(0.0, translation, (n, 3))
    out[:, :3, 3] = new_tip - FINGERTIP_OFFSET * out[:, :3, 2]
    return out


def random_grasps(
    mesh: trimesh.Trimesh,
    n: int,
    rng: np.random.Generator,
    *,
    standoff: float = 0.02,
    depth: tuple[float, float] = (0.0, 0.04),
) -> np.ndarray:
    """``n`` poses ``(n, 4, 4)`` near the surface with uniform random orientation (object
    frame): a surface point is moved ``U(0, standoff)`` m out along its normal and the base
    placed so that point lies ``U(depth)`` m behind the fingertip centre."""
    p, normal = sample_surface(mesh, n, rng)
    R = random_rotations(rng, n)
    target = p + rng.uniform(0.0, standoff, (n, 1)) * normal
    behind = rng.uniform(depth[0], depth[1], n)
    T = np.zeros((n, 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = target - (FINGERTIP_OFFSET - behind)[:, None] * R[:, :, 2]
    T[:, 3, 3] = 1.0
    return T


def sample_candidates(
    mesh: trimesh.Trimesh,
    n: int,
    rng: np.random.Generator,
    mix: CandidateMix | None = None,
    *,
    screen: Screen | None = None,
    rolls: int = 8,
) -> Candidates:
    """``n`` candidates on ``mesh`` (object frame, m) in the proportions of ``mix``: antipodal
    grasps (screened by ``screen`` over ``rolls`` rolls per pair, when given), perturbations of
    those, and random poses near the surface.

    Where the mesh gives fewer antipodal grasps than asked, the shortfall is filled with random
    poses (and with random poses only where there are none to perturb).
    """
    n_anti, n_pert, n_rand = (mix or CandidateMix()).counts(n)
    anti = np.zeros((0, 4, 4))
    if n_anti or n_pert:
        # perturbations need something to perturb even when the mix asks for no antipodal grasp
        anti, _ = antipodal_grasps(mesh, max(n_anti, 1), rng, rolls=rolls, screen=screen)
    seeds, anti = anti, anti[:n_anti]
    if len(seeds) == 0:
        n_rand, n_pert = n_rand + n_pert, 0
    pert = perturb_grasps(seeds, n_pert, rng) if n_pert else np.zeros((0, 4, 4))
    n_rand += n_anti - len(anti)
    rand = random_grasps(mesh, n_rand, rng) if n_rand else np.zeros((0, 4, 4))
    poses = np.concatenate([anti, pert, rand])
    source = np.repeat(
        np.array([ANTIPODAL, PERTURBED, RANDOM], dtype=np.uint8), [len(anti), len(pert), len(rand)]
    )
    return Candidates(poses=poses, source=source)


# --- helpers ------------------------------------------------------------------------------------


def _perpendicular_basis(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit ``u, v (k, 3)`` with ``(x, u, v)`` right-handed orthonormal, for unit ``x (k, 3)``."""
    # cross with the world axis least aligned with x: never (nearly) parallel
    helper = np.eye(3)[np.argmin(np.abs(x), axis=1)]
    u = np.cross(x, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(x, u)


def _cone_directions(axis: np.ndarray, half_angle: float, rng: np.random.Generator) -> np.ndarray:
    """Unit directions ``(k, 3)`` uniform on the spherical cap of ``half_angle`` rad about each
    unit ``axis (k, 3)``."""
    k = len(axis)
    cos_a = 1.0 - rng.random(k) * (1.0 - np.cos(half_angle))
    sin_a = np.sqrt(np.maximum(0.0, 1.0 - cos_a**2))
    phi = rng.uniform(0.0, 2 * np.pi, k)
    u, v = _perpendicular_basis(axis)
    return (cos_a[:, None] * axis
            + sin_a[:, None] * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v))
