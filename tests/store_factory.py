"""Small, self-consistent acbins stores for tests (no rendering, no meshes).

:func:`make_store` writes a store with the real writer: every object is a sphere of radius
``RADIUS`` whose centre moves with the object index; each view is a real rigid OpenCV camera
(``se3.look_at``) at 0.7-0.9 m looking at the centre; its points are the sphere's camera-facing
samples in the camera frame; grasps are object-frame rigid poses whose fingertip centre sits at
the sphere centre; ``views/grasps = pose_to_7(inv(camera_pose) @ pose)``; labels come from
:class:`acbins.bins.BinSpec` applied to the stored (float32) camera-frame grasps, as the labeller
does. Everything is deterministic in ``seed``.

Known numbers (used by tests as hand-computed values): object ``i``'s grasp ``g`` succeeds iff
``(g + i) % 3 != 0``; view ``v`` has ``n_points - 7 * v`` points (clipped at 0), except the
views listed in ``empty_views``, which have none.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

import acbins.store as S
from acbins import se3
from acbins.bins import BinSpec
from acbins.conventions import FINGERTIP_OFFSET

RADIUS = 0.05  # m
CATEGORIES = ("Mug", "Bowl", "Can", "Box", "Cup")


@dataclass
class FactoryStore:
    """What :func:`make_store` wrote: the path, the objects, and per-object float64 inputs."""

    path: Path
    objects: list[S.ObjectEntry]
    data: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)  # done objects only
    labels: dict[str, dict[int, np.ndarray]] = field(default_factory=dict)
    failed: dict[int, str] = field(default_factory=dict)
    pending: tuple[int, ...] = ()

    def open(self) -> S.Store:
        return S.open(self.path)


def object_entry(i: int) -> S.ObjectEntry:
    cat = CATEGORIES[i % len(CATEGORIES)]
    split = "test" if i % 3 == 2 else "train"
    return S.ObjectEntry(
        f"{cat}_{i:04x}{'ab' * 8}_{0.01 * (i + 1):.2f}", cat, f"{i:064x}", split, 0.01 * (i + 1)
    )


def success_of(i: int, n_grasps: int) -> np.ndarray:
    """Object ``i``'s success labels: grasp ``g`` succeeds iff ``(g + i) % 3 != 0``."""
    return (np.arange(n_grasps) + i) % 3 != 0


def centre_of(i: int) -> np.ndarray:
    """Object ``i``'s sphere centre (object frame, metres)."""
    return np.array([0.01 * i, -0.02 * i, 0.05])


def sphere(i: int) -> trimesh.Trimesh:
    """Object ``i``'s mesh: a sphere of ``RADIUS`` at its centre (object frame)."""
    m = trimesh.creation.icosphere(subdivisions=2, radius=RADIUS)
    m.apply_translation(centre_of(i))
    return m


def n_points_of(n_views: int, n_points: int, empty: set[int]) -> np.ndarray:
    n = np.clip(n_points - 7 * np.arange(n_views), 0, n_points).astype(np.int32)
    n[sorted(v for v in empty if v < n_views)] = 0
    return n


def object_data(
    i: int, n_views: int, n_grasps: int, n_points: int, seed: int, empty: set[int]
) -> dict[str, np.ndarray]:
    """Consistent inputs of ``write_object`` for object ``i`` (float64, metres)."""
    rng = np.random.default_rng([seed, i])
    centre = centre_of(i)
    dirs = rng.normal(size=(n_views, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    eye = centre + dirs * rng.uniform(0.7, 0.9, size=(n_views, 1))
    camera_pose = se3.look_at(eye, centre, np.array([0.0, 0.0, 1.0]))

    # Sphere samples; those facing a camera are its "rendered" points.
    m = 8 * n_points + 64
    normals = rng.normal(size=(m, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    surface = centre + RADIUS * normals
    counts = n_points_of(n_views, n_points, empty)
    points = np.zeros((n_views, n_points, 3))
    for v in range(n_views):
        facing = np.flatnonzero(np.einsum("mk,k->m", normals, eye[v] - centre) > 0)
        take = surface[facing[: counts[v]]]
        points[v, : len(take)] = se3.transform_points(se3.inverse(camera_pose[v]), take)

    R = se3.random_rotations(rng, n_grasps)
    pose = np.zeros((n_grasps, 4, 4))
    pose[:, :3, :3] = R
    pose[:, :3, 3] = centre - R[:, :, 2] * FINGERTIP_OFFSET  # fingertips at the centre
    pose[:, 3, 3] = 1.0
    cam_grasps = se3.inverse(camera_pose)[:, None] @ pose[None]
    return {
        "pose": pose,
        "success": success_of(i, n_grasps),
        "camera_pose": camera_pose,
        "points": points,
        "n_points": counts,
        "grasps7": se3.pose_to_7(cam_grasps),
        "source_index": rng.permutation(4 * n_grasps)[:n_grasps],  # a subset of the file's rows
    }


def labels_from_grasps7(grasps7: np.ndarray, spec: BinSpec) -> np.ndarray:
    """``[c_pitch, c_yaw]`` of stored (float32) camera-frame grasps ``(..., 7)``."""
    return spec.label_poses(se3.pose_from_7(np.asarray(grasps7, dtype=np.float32)))


def make_store(
    path: str | Path,
    *,
    n_objects: int = 3,
    n_views: int = 4,
    n_grasps: int = 20,
    n_points: int = 64,
    specs: tuple[str, ...] = ("y8p4",),
    failed: tuple[int, ...] = (),
    pending: tuple[int, ...] = (),
    empty_views: dict[int, set[int]] | None = None,
    seed: int = 0,
    source_index: bool = True,
) -> FactoryStore:
    """Write a store at ``path``; objects in ``failed`` get a render failure record, those in
    ``pending`` nothing; the others their data and labels of every spec in ``specs``.

    ``empty_views`` maps an object index to views with no points (default: object 0, view 3).
    ``source_index=False`` leaves ``grasps/source_index`` unwritten (as a format 1.0 writer did).
    """
    path = Path(path)
    empty_views = {0: {3}} if empty_views is None else empty_views
    objects = [object_entry(i) for i in range(n_objects)]
    settings = {"views": n_views, "grasps": n_grasps, "points": n_points, "seed": seed}
    S.create_store(path, settings=settings, objects=objects)
    fs = FactoryStore(path, objects, pending=tuple(pending))
    for i in range(n_objects):
        if i in failed:
            msg = f"synthetic failure of object {i}"
            S.write_failure(path, i, "render", RuntimeError(msg))
            fs.failed[i] = msg
        elif i not in pending:
            d = object_data(i, n_views, n_grasps, n_points, seed, empty_views.get(i, set()))
            if not source_index:
                d.pop("source_index")
            S.write_object(path, i, S.ObjectData(**d))
            fs.data[i] = d
    for name in specs:
        spec = BinSpec.parse(name)
        S.create_labels(path, spec, {"bins": spec.as_dict()})
        fs.labels[name] = {}
        for i, d in fs.data.items():
            lab = labels_from_grasps7(d["grasps7"], spec)
            S.write_labels(path, spec, i, lab)
            fs.labels[name][i] = lab
    return fs
