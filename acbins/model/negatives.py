"""Hard negatives for the evaluator: successful grasps perturbed, labelled by the oracle.

6-DOF GraspNet (Mousavian et al. 2019) perturbs successful grasps (translation up to 3 cm,
rotation up to ~0.6 rad) and labels the results with collision / quality checks; here the
labels come from :class:`acbins.grasps.oracle.GraspOracle` on the object's mesh, so a
perturbed grasp may well succeed (it is then a positive), as the issue asks: never assumed to
fail. Poses are object-frame (metres) until :meth:`HardNegatives.for_view` puts them in a
view's centred camera frame.

The mesh: :meth:`acbins.store.reader.Store.mesh` (through the store's source folder, checked
against ``objects/mesh_sha256``: :mod:`acbins.store.meshes`). An object whose mesh is
unreachable (moved source, other hash) gets no hard negatives; the trainer says how many
objects that is.
"""

from __future__ import annotations

import numpy as np

from acbins import se3
from acbins.grasps.oracle import GraspOracle
from acbins.seeds import Stream, rng_for
from acbins.store.meshes import MeshLookup
from acbins.store.reader import Store

MAX_TRANSLATION = 0.03  # m, 6-DOF GraspNet's perturbation range
MAX_ROTATION = 0.6  # rad

def perturb(poses: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` grasps ``(n, 4, 4)``, each one of ``poses (G, 4, 4)`` moved in its own grasp frame
    by a rotation of up to ``MAX_ROTATION`` about a random axis and a translation of up to
    ``MAX_TRANSLATION`` in a random direction (uniform magnitudes)."""
    src = poses[rng.integers(len(poses), size=n)]
    axis = rng.normal(size=(n, 3))
    d = rng.normal(size=(n, 3))
    delta = np.tile(np.eye(4), (n, 1, 1))
    delta[:, :3, :3] = se3.rotation_about(axis, rng.uniform(0, MAX_ROTATION, n))
    delta[:, :3, 3] = d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(
        0, MAX_TRANSLATION, (n, 1)
    )
    return src @ delta


class HardNegatives:
    """Per-object perturbed grasps with oracle labels, made on first use and kept.

    ``per_object`` perturbed grasps per object, seeded by ``(seed, object)``; ``lookup``
    replaces :meth:`Store.mesh <acbins.store.reader.Store.mesh>` (e.g. in tests).
    """

    def __init__(
        self,
        store: Store,
        per_object: int = 256,
        seed: int = 0,
        lookup: MeshLookup | None = None,
    ) -> None:
        self.store, self.per_object, self.seed = store, int(per_object), int(seed)
        self.lookup = lookup or store.mesh
        self._cache: dict[int, tuple[np.ndarray, np.ndarray] | None] = {}

    def counts(self) -> tuple[int, int]:
        """Objects tried so far: (with hard negatives, without: no mesh or no success)."""
        made = list(self._cache.values())
        return sum(m is not None for m in made), sum(m is None for m in made)

    def of_object(self, index: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Object-frame perturbed poses ``(H, 4, 4)`` and their oracle labels ``(H,)``, or
        None when the mesh is unreachable or the object has no successful grasp."""
        if index not in self._cache:
            self._cache[index] = self._make(index)
        return self._cache[index]

    def _make(self, index: int) -> tuple[np.ndarray, np.ndarray] | None:
        mesh = self.lookup(index)
        g = self.store.grasps(index)
        ok = np.asarray(g.pose, dtype=np.float64)[np.asarray(g.success, dtype=bool)]
        if mesh is None or len(ok) == 0:
            return None
        rng = rng_for(Stream.HARD_NEGATIVES, self.seed, index)
        poses = perturb(ok, self.per_object, rng)
        return poses, GraspOracle(mesh).label(poses)

    def for_view(
        self,
        index: int,
        camera_pose: np.ndarray,
        shift: np.ndarray,
        k: int,
        rng: np.random.Generator,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Up to ``k`` of object ``index``'s perturbed grasps in a view's centred camera frame:
        poses ``(k, 4, 4)`` (identity padding), labels ``(k,)`` and mask ``(k,)``."""
        poses = np.tile(np.eye(4), (k, 1, 1))
        labels = np.zeros(k, dtype=bool)
        mask = np.zeros(k, dtype=bool)
        made = self.of_object(index)
        if made is None or k == 0:
            return poses, labels, mask
        P, y = made
        pick = rng.choice(len(P), min(k, len(P)), replace=False)
        cam = se3.inverse(np.asarray(camera_pose, dtype=np.float64)) @ P[pick]
        cam[:, :3, 3] -= shift
        poses[: len(pick)], labels[: len(pick)], mask[: len(pick)] = cam, y[pick], True
        return poses, labels, mask
