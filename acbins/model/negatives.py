"""Hard negatives for the evaluator: successful grasps perturbed, labelled by a judge.

6-DOF GraspNet (Mousavian et al. 2019) perturbs successful grasps (translation up to 3 cm,
rotation up to ~0.6 rad) and labels the results with collision / quality checks; here the
labels come from a judge of the registry (:func:`acbins.grasps.judges.make_judge`) on the
object's mesh, so a perturbed grasp may well succeed (it is then a positive), as the issue asks:
never assumed to fail.

* ``oracle`` (the default, as before): :class:`acbins.grasps.oracle.GraspOracle`; an object's
  pool is drawn from the *training* seed and the object's index
  (``Stream.HARD_NEGATIVES``), made in memory on first use (the oracle costs milliseconds).
* ``physics``: the MuJoCo shake test (the world whose labels come from it, issue 25). A grasp
  costs ~5-15 ms, so an object's pool is *fixed*: drawn from ``pool_seed`` and the object id
  (``Stream.HARD_NEGATIVE_POOL``), whatever the training seed, judged once with the object's
  physical properties from its grasp file and kept on disk (:mod:`acbins.model.negative_pool`),
  so that every run and seed reuses it. Grasps whose outcome the judge does not know (a
  simulation that stayed unstable) are left out of the pool, never counted as failures.

Poses are object-frame (metres) until :meth:`HardNegatives.for_view` puts them in a view's
centred camera frame.

The mesh: :meth:`acbins.store.reader.Store.mesh` (through the store's source folder, checked
against ``objects/mesh_sha256``: :mod:`acbins.store.meshes`). An object whose mesh is
unreachable (moved source, other hash) gets no hard negatives; the trainer says how many
objects that is.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from acbins import se3
from acbins.grasps.judges import JudgeName, check_available, judge_parameters, make_judge
from acbins.model import negative_pool as pool
from acbins.seeds import Stream, rng_for
from acbins.store.meshes import MeshLookup
from acbins.store.reader import Store

MAX_TRANSLATION = 0.03  # m, 6-DOF GraspNet's perturbation range
MAX_ROTATION = 0.6  # rad
PER_OBJECT = 256  # perturbed grasps in an object's pool

# (judge name, mesh, object_info, cache dir of the decompositions) -> a judge (registry's)
JudgeFactory = Callable[..., Any]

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
    """Per-object pools of perturbed grasps with a judge's labels, made on first use and kept.

    ``per_object`` perturbed grasps per object (default :data:`PER_OBJECT`). ``judge``:
    ``oracle`` (each pool seeded by ``(seed, object index)``, in memory) or ``physics`` (seeded
    by ``(pool_seed, object id)``, cached under ``cache_dir``, default
    :func:`acbins.model.negative_pool.default_root`; its decompositions in
    ``cache_dir/coacd``). ``lookup`` replaces :meth:`Store.mesh
    <acbins.store.reader.Store.mesh>` (e.g. in tests); ``make`` replaces
    :func:`acbins.grasps.judges.make_judge`.
    """

    def __init__(
        self,
        store: Store,
        per_object: int | None = None,
        seed: int = 0,
        lookup: MeshLookup | None = None,
        *,
        judge: str = JudgeName.oracle.value,
        pool_seed: int = 0,
        cache_dir: str | Path | None = None,
        make: JudgeFactory | None = None,
    ) -> None:
        check_available(judge)
        self.store, self.seed = store, int(seed)
        self.per_object = int(PER_OBJECT if per_object is None else per_object)
        self.lookup = lookup or store.mesh
        self.judge, self.pool_seed = str(judge), int(pool_seed)
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self.make = make or _make_judge
        self._cache: dict[int, tuple[np.ndarray, np.ndarray] | None] = {}
        self.errors: dict[int, str] = {}  # object index -> why its judge could not judge it
        self.judged_seconds = 0.0  # wall time spent making pools here (not read from disk)
        self.judged_cpu_seconds = 0.0
        self.sim_cpu_seconds = 0.0  # of which the simulation (the rest: decomposition, scene)
        self.judged_objects = 0
        self.cached_objects = 0  # pools read from the disk cache

    @property
    def fixed(self) -> bool:
        """Whether the pools are fixed per object and kept on disk (the physics judge)."""
        return self.judge != JudgeName.oracle

    def counts(self) -> tuple[int, int]:
        """Objects tried so far: (with hard negatives, without: no mesh, no success, or the
        judge failed on it)."""
        made = list(self._cache.values())
        return sum(m is not None for m in made), sum(m is None for m in made)

    def of_object(self, index: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Object-frame perturbed poses ``(H, 4, 4)`` and their labels ``(H,)``, or None when
        the mesh is unreachable, the object has no successful grasp or its judge failed."""
        if index not in self._cache:
            self._cache[index] = self._make(index)
        return self._cache[index]

    def prepare(self, indices: Any) -> None:
        """Make (or read) the pools of ``indices`` now, so a slow judge's cost is paid before
        training rather than inside its first epoch."""
        for i in np.asarray(indices, dtype=np.int64).tolist():
            self.of_object(int(i))

    def _make(self, index: int) -> tuple[np.ndarray, np.ndarray] | None:
        g = self.store.grasps(index)
        ok = np.asarray(g.pose, dtype=np.float64)[np.asarray(g.success, dtype=bool)]
        if len(ok) == 0:
            return None
        if not self.fixed:
            mesh = self.lookup(index)
            if mesh is None:
                return None
            rng = rng_for(Stream.HARD_NEGATIVES, self.seed, index)
            poses = perturb(ok, self.per_object, rng)
            return poses, self.make(self.judge, mesh, None, None).label(poses)
        return self._make_fixed(index, ok)

    def _make_fixed(self, index: int, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        oid = str(self.store.objects.id[index])
        # the object's grasp-file properties, as `acbins synth` judged it with (None without)
        info = self.store.object_info(index)
        root = self.cache_dir or pool.default_root()
        key = pool.pool_key(
            mesh_sha256=str(self.store.objects.mesh_sha256[index]), object_id=oid,
            source_poses=ok, judge=judge_parameters(self.judge), object_info=info,
            seed=self.pool_seed, size=self.per_object,
            perturbation={"max_translation": MAX_TRANSLATION, "max_rotation": MAX_ROTATION},
        )  # fmt: skip
        cached = pool.read_pool(root, key)
        if cached is not None:
            self.cached_objects += 1
            return cached
        mesh = self.lookup(index)
        if mesh is None:
            return None
        t0, c0 = time.perf_counter(), time.process_time()
        poses = perturb(ok, self.per_object, rng_for(Stream.HARD_NEGATIVE_POOL, self.pool_seed,
                                                     oid))  # fmt: skip
        verdict = self.make(self.judge, mesh, info, root / "coacd").judge(poses)
        self.judged_seconds += time.perf_counter() - t0
        self.judged_cpu_seconds += time.process_time() - c0
        self.judged_objects += 1
        self.sim_cpu_seconds += float(getattr(verdict, "sim_cpu_seconds", 0.0) or 0.0)
        if getattr(verdict, "error", None):
            self.errors[index] = str(verdict.error)
            return None
        success = np.asarray(verdict.success, dtype=bool).reshape(len(poses))
        known = np.asarray(getattr(verdict, "known", np.ones(len(poses), bool)), dtype=bool)
        made = poses[known], success[known]
        pool.write_pool(root, key, *made)
        return made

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


def _make_judge(name: str, mesh: Any, object_info: dict | None, cache_dir: Path | None) -> Any:
    """The registry's judge of ``mesh``; the oracle exactly as before (its default friction:
    the grasp file's is not read, so that oracle pools stay what they were)."""
    if name == JudgeName.oracle:
        return make_judge(name, mesh)
    return make_judge(name, mesh, object_info=object_info, cache_dir=cache_dir)
