"""The grasp oracle: is a Panda grasp on a mesh a good grasp? The success measure of acbins.

A grasp ``T`` (4 x 4, object frame, metres; grasp frame of :mod:`acbins.conventions`) succeeds
when all of these hold, checked in this order (the first one that fails is the reason code):

1. ``INVALID`` (4) if ``T`` is not a finite rigid transform.
2. ``COLLISION`` (1) if the open gripper (palm and both fingers at ``opening``, the boxes of
   :func:`acbins.gripper.gripper_boxes`) meets the object: a box crosses the surface
   (python-fcl, the mesh's BVH built once), a connected part of the object lies wholly inside
   a box, or, where the mesh is watertight with consistent winding, a box lies wholly inside
   the object.
3. ``NO_CONTACT`` (2) unless both finger pads touch the object when they close along x: rays
   from a grid of points over each pad, inward along the closing axis (embree through
   ``mesh.ray``), must hit the object within the closing region from both sides. Each side's
   contact is its hit nearest to its pad (where that pad stops first).
4. ``FRICTION`` (3) unless both contacts are antipodal within a friction cone: the surface
   normal at each contact makes an angle below ``arctan(friction)`` with the closing line (the
   grasp's x axis, the direction in which a flat pad pushes).
5. ``TOO_NARROW`` (5) if the gap between the pads at contact is below ``min_width`` (off by
   default).

Friction: ``friction`` = 1.0 by default, the coefficient Acronym's FleX simulation used
(``object/friction`` in every Acronym file), so that the cone test asks the question the
labels answer, with the simulator's own physics parameter (cone half-angle 45 degrees).
A conservative 0.5 (half-angle 26.6 degrees, keeping half of the friction in reserve against
gravity and FleX's shaking) was compared on the Acronym mug sample and agreed worse with its
FleX labels (accuracy 0.49 against 0.68). There, grasps of the thin wall (gap under 2 cm)
succeeded 93% of the time at any contact angle (presumably the part turns until it lies flat
between the pads), while grasps across the whole body mostly failed beyond ~10 degrees: a
single cone cannot model both. Neither value was fitted.

Not modelled: the object moving while the fingers close (FleX lets it slide into the gripper),
the object's mass and the shaking itself, the rest of the robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import fcl
import numpy as np
import trimesh

from acbins import se3
from acbins.conventions import APPROACH_AXIS, CLOSING_AXIS, MAX_OPENING
from acbins.gripper import fcl_gripper, gripper_boxes, pad_samples

DEFAULT_FRICTION = 1.0  # FleX's friction in Acronym; see the module docstring
DEFAULT_PAD_SAMPLES = (5, 5)  # rays per pad along y and z: ~3.5 x 3.7 mm apart on the pad
_MAX_REPRESENTATIVES = 256  # vertices, one per connected part, tested against the boxes


class Reason(IntEnum):
    """Why a grasp failed (the first check it failed, in the order of the module docstring)."""

    OK = 0
    COLLISION = 1
    NO_CONTACT = 2
    FRICTION = 3
    INVALID = 4
    TOO_NARROW = 5


@dataclass(frozen=True)
class OracleResult:
    """The oracle's verdict on ``G`` grasps, object frame, metres.

    ``contacts[:, 0]`` is the contact of the finger on the grasp's -x side, ``contacts[:, 1]``
    that of the +x finger; ``normals`` are the unit face normals there (as wound in the mesh);
    ``width`` is the gap between the pads when both touch. All three are NaN where a grasp got
    no contact on both sides (reasons 1, 2, 4).
    """

    success: np.ndarray  # (G,) bool
    reason: np.ndarray  # (G,) uint8, Reason codes
    contacts: np.ndarray  # (G, 2, 3) float64
    normals: np.ndarray  # (G, 2, 3) float64
    width: np.ndarray  # (G,) float64

    def __len__(self) -> int:
        return len(self.success)

    def counts(self) -> dict[str, int]:
        """How many grasps ended with each reason, by name."""
        return {r.name.lower(): int(np.count_nonzero(self.reason == r)) for r in Reason}


def _empty_result(n: int) -> OracleResult:
    return OracleResult(
        success=np.zeros(n, dtype=bool),
        reason=np.full(n, Reason.INVALID, dtype=np.uint8),
        contacts=np.full((n, 2, 3), np.nan),
        normals=np.full((n, 2, 3), np.nan),
        width=np.full(n, np.nan),
    )


def _unit_face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals of the faces as wound; zero for degenerate faces."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


def _representatives(mesh: trimesh.Trimesh) -> np.ndarray:
    """One vertex per connected part of the mesh (the largest parts first, at most
    ``_MAX_REPRESENTATIVES``): a part that no box surface crosses is wholly inside a box iff
    this vertex is."""
    labels = trimesh.graph.connected_component_labels(
        mesh.face_adjacency, node_count=len(mesh.faces)
    )
    _, first_face, sizes = np.unique(labels, return_index=True, return_counts=True)
    parts = np.argsort(-sizes, kind="stable")[:_MAX_REPRESENTATIVES]
    return np.asarray(mesh.vertices[mesh.faces[first_face[parts], 0]], dtype=np.float64)


class GraspOracle:
    """Batched success check of Panda grasps on one mesh (see the module docstring).

    ``mesh`` is in the object frame, metres; it need not be watertight (the only check that
    needs a closed, consistently wound surface, "a box wholly inside the object", is skipped
    when it is not). The fcl BVH and the ray intersector are built once here and reused by
    every :meth:`evaluate`.
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        *,
        friction: float = DEFAULT_FRICTION,
        opening: float = MAX_OPENING,
        min_width: float = 0.0,
        pad_grid: tuple[int, int] = DEFAULT_PAD_SAMPLES,
        chunk_size: int = 4096,
    ) -> None:
        if not isinstance(mesh, trimesh.Trimesh):
            raise TypeError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces, dtype=np.int64)
        if len(faces) == 0 or not np.isfinite(vertices).all():
            raise ValueError("mesh must have faces and finite vertices")
        boxes = gripper_boxes(opening)  # checks the opening
        friction = float(friction)
        if not (np.isfinite(friction) and friction > 0):
            raise ValueError(f"friction must be a positive number, got {friction}")
        if not (np.isfinite(min_width) and 0.0 <= min_width < opening):
            raise ValueError(f"min_width must be in [0, opening), got {min_width}")
        if chunk_size < 1:
            raise ValueError(f"chunk_size must be positive, got {chunk_size}")

        self.friction = friction
        self.opening = float(opening)
        self.min_width = float(min_width)
        self.chunk_size = int(chunk_size)
        # the cone test compares |cos| of normal and closing axis with cos(arctan(mu))
        self._cos_limit = 1.0 / np.sqrt(1.0 + friction**2)

        # a private copy: the oracle caches (BVH, embree scene) must not follow later edits
        # (merged vertices, so that connectivity and watertightness are those of the surface)
        self._mesh = trimesh.Trimesh(vertices, faces, process=True, validate=False)
        vertices = self._vertices = np.asarray(self._mesh.vertices, dtype=np.float64)
        faces = self._faces = np.asarray(self._mesh.faces, dtype=np.int64)
        self._normals = _unit_face_normals(vertices, faces)
        self._ray = self._mesh.ray
        bvh = fcl.BVHModel()
        bvh.beginModel(len(vertices), len(faces))
        bvh.addSubModel(vertices, faces)
        bvh.endModel()
        self._mesh_obj = fcl.CollisionObject(bvh, fcl.Transform())
        self._request = fcl.CollisionRequest()
        self._aabb_centre = (vertices.min(0) + vertices.max(0)) / 2
        self._aabb_half = (vertices.max(0) - vertices.min(0)) / 2
        self._reps = _representatives(self._mesh)
        # +1 / -1: which way the faces point out of a closed surface; 0: not known
        self._outward = 0.0
        if self._mesh.is_watertight and self._mesh.is_winding_consistent:
            self._outward = float(np.sign(self._mesh.volume))

        self._box_objs = fcl_gripper(self.opening)
        self._box_centre = np.array([b.centre for b in boxes])
        self._box_half = np.array([b.extents for b in boxes]) / 2
        self._box_lower = np.array([b.lower for b in boxes])
        self._box_upper = np.array([b.upper for b in boxes])

        yz = pad_samples(*pad_grid)
        s = len(yz)
        self._pad_origins = np.zeros((2, s, 3))  # grasp frame: the -x pad, then the +x pad
        self._pad_origins[:, :, 1:] = yz
        self._pad_origins[0, :, 0] = -self.opening / 2
        self._pad_origins[1, :, 0] = self.opening / 2
        self._pad_dirs = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])  # each pad looks inward

    @property
    def mesh(self) -> trimesh.Trimesh:
        """The oracle's own copy of the object mesh (object frame, metres)."""
        return self._mesh

    @property
    def oriented(self) -> bool:
        """Whether the mesh is closed and consistently wound (the "inside" test is on)."""
        return self._outward != 0.0

    def label(self, poses: np.ndarray) -> np.ndarray:
        """Success labels, bool ``(G,)``, of grasps ``poses (G, 4, 4)`` in the object frame."""
        return self.evaluate(poses).success

    def evaluate(self, poses: np.ndarray) -> OracleResult:
        """Evaluate grasps ``poses (G, 4, 4)`` (object frame, metres): success, reason codes,
        contacts and widths (see :class:`OracleResult`)."""
        poses = np.asarray(poses, dtype=np.float64)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            raise ValueError(f"poses must have shape (G, 4, 4), got {poses.shape}")
        out = _empty_result(len(poses))
        idx = np.flatnonzero(se3.is_rigid(poses))
        for start in range(0, len(idx), self.chunk_size):
            sel = idx[start : start + self.chunk_size]
            reason, contacts, normals, width = self._evaluate_rigid(poses[sel])
            out.reason[sel] = reason
            out.contacts[sel] = contacts
            out.normals[sel] = normals
            out.width[sel] = width
        out.success[:] = out.reason == Reason.OK
        return out

    # --- the checks, on a chunk of rigid poses -----------------------------------------------
    def _evaluate_rigid(self, P: np.ndarray):
        n = len(P)
        reason = np.full(n, Reason.COLLISION, dtype=np.uint8)
        contacts = np.full((n, 2, 3), np.nan)
        normals = np.full((n, 2, 3), np.nan)
        width = np.full(n, np.nan)

        free = np.flatnonzero(~self._collides(P))
        if len(free) == 0:
            return reason, contacts, normals, width
        Pf = P[free]
        c, nrm, w, touch = self._contacts(Pf)
        contacts[free] = c
        normals[free] = nrm
        width[free] = w

        closing = Pf[:, :3, CLOSING_AXIS]
        cos = np.abs(np.einsum("gsi,gi->gs", np.nan_to_num(nrm), closing))
        in_cone = np.all(cos >= self._cos_limit - 1e-12, axis=1)
        wide = np.nan_to_num(w) >= self.min_width
        r = np.full(len(free), Reason.OK, dtype=np.uint8)
        r[~wide] = Reason.TOO_NARROW
        r[~in_cone] = Reason.FRICTION
        r[~touch] = Reason.NO_CONTACT
        reason[free] = r
        return reason, contacts, normals, width

    def _collides(self, P: np.ndarray) -> np.ndarray:
        """Whether the open gripper at each pose ``(n, 4, 4)`` meets the object: bool (n,)."""
        R = P[:, :3, :3]
        t = P[:, :3, 3]
        # Cull with box-vs-AABB overlap before fcl: the world AABB of a rotated box has half
        # extents |R| @ h. Grasps far from the object never reach fcl's per-grasp Python call.
        Rt = np.swapaxes(R, 1, 2)
        centres = self._box_centre @ Rt + t[:, None]
        half = self._box_half @ np.abs(Rt)
        near = np.all(np.abs(centres - self._aabb_centre) <= half + self._aabb_half + 1e-9, axis=-1)
        hit = np.zeros(len(P), dtype=bool)
        # python-fcl has no batch query; moving the one mesh object into each grasp frame (one
        # transform per grasp) against fixed boxes measured ~2x faster than moving 3 boxes.
        inv = se3.inverse(P)
        obj, req, boxes = self._mesh_obj, self._request, self._box_objs
        cand = np.flatnonzero(near.any(axis=1))
        for g, rot, trans, row in zip(
            cand.tolist(), inv[cand, :3, :3], inv[cand, :3, 3], near[cand].tolist(), strict=True
        ):
            obj.setTransform(fcl.Transform(rot, trans))
            for box, close in zip(boxes, row, strict=True):
                if close and fcl.collide(box, obj, req):
                    hit[g] = True
                    break

        # a connected part of the object wholly inside a box (no surface crossing for fcl)
        q = (self._reps[None] - t[:, None]) @ R  # grasp frame: R^T (v - t), as row vectors
        inside_box = (q[:, :, None] >= self._box_lower) & (q[:, :, None] <= self._box_upper)
        hit |= inside_box.all(axis=-1).any(axis=(1, 2))

        # a box wholly inside a closed object: a ray from its centre leaves through a face
        # that points along the ray (parity-free, one hit per ray)
        if self.oriented:
            rest = np.flatnonzero(~hit)
            if len(rest):
                o = centres[rest].reshape(-1, 3)
                d = np.repeat(P[rest, :3, APPROACH_AXIS], len(self._box_objs), axis=0)
                tri = self._ray.intersects_first(o, d)
                hits = tri >= 0
                facing = np.zeros(len(tri))
                facing[hits] = np.einsum("ri,ri->r", self._normals[tri[hits]], d[hits])
                inside = (facing * self._outward > 0).reshape(len(rest), -1).any(axis=1)
                hit[rest[inside]] = True
        return hit

    def _contacts(self, P: np.ndarray):
        """Pad contacts of collision-free grasps ``(n, 4, 4)``: points and normals
        ``(n, 2, 3)`` (NaN where a side has none), the gap at contact ``(n,)`` and whether both
        sides touch ``(n,)``."""
        n = len(P)
        R = P[:, :3, :3]
        t = P[:, :3, 3]
        s = self._pad_origins.shape[1]
        Rt = np.swapaxes(R, 1, 2)
        org = (self._pad_origins.reshape(-1, 3) @ Rt + t[:, None]).reshape(n, 2, s, 3)
        D = np.broadcast_to((self._pad_dirs @ Rt)[:, :, None], org.shape)
        o = org.reshape(-1, 3)
        d = np.ascontiguousarray(D).reshape(-1, 3)
        tri = self._ray.intersects_first(o, d)
        dist = np.full(len(tri), np.inf)
        hits = np.flatnonzero(tri >= 0)
        if len(hits):
            dist[hits] = self._ray_distance(o[hits], d[hits], tri[hits])
        # a hit counts only inside the closing region: up to the other pad
        dist[(dist < -1e-9) | (dist > self.opening + 1e-9)] = np.inf
        dist = np.maximum(dist, 0.0).reshape(n, 2, s)
        tri = tri.reshape(n, 2, s)

        k = np.argmin(dist, axis=2)  # the first sample of a tie is the pad-centre one
        dmin = np.take_along_axis(dist, k[..., None], axis=2)[..., 0]
        side = np.isfinite(dmin)
        touch = side.all(axis=1)
        origin = np.take_along_axis(org, k[..., None, None], axis=2)[:, :, 0]
        points = origin + np.where(side, dmin, np.nan)[..., None] * D[:, :, 0]
        ktri = np.take_along_axis(tri, k[..., None], axis=2)[..., 0]
        normals = np.where(side[..., None], self._normals[np.where(side, ktri, 0)], np.nan)
        width = np.where(touch, np.maximum(self.opening - dmin.sum(axis=1), 0.0), np.nan)
        return points, normals, width, touch

    def _ray_distance(self, o: np.ndarray, d: np.ndarray, tri: np.ndarray) -> np.ndarray:
        """Distance along unit rays ``o + s d`` to the plane of the face each one hit."""
        nrm = self._normals[tri]
        v0 = self._vertices[self._faces[tri, 0]]
        denom = np.einsum("ri,ri->r", d, nrm)
        num = np.einsum("ri,ri->r", v0 - o, nrm)
        ok = np.abs(denom) > 1e-12
        s = np.divide(num, denom, out=np.zeros_like(num), where=ok)
        # grazing hits and degenerate faces: project the face centroid on the ray instead
        if not ok.all():
            bad = ~ok
            cen = self._vertices[self._faces[tri[bad]]].mean(axis=1)
            s[bad] = np.einsum("ri,ri->r", cen - o[bad], d[bad])
        return s


def label_grasps(mesh: trimesh.Trimesh, poses: np.ndarray, **kwargs) -> np.ndarray:
    """Success labels, bool ``(G,)``, of grasps ``poses (G, 4, 4)`` on ``mesh`` (both in the
    object frame, metres); ``kwargs`` go to :class:`GraspOracle`."""
    return GraspOracle(mesh, **kwargs).label(poses)
