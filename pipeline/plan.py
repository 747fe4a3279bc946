"""Stage 1, plan: list a source folder's objects, hash their inputs, give each a seed and a split.

Everything here is deterministic and independent of the order objects are listed or inspected
in: an object's seed is ``acbins.seeds.object_seed(root_seed, id)`` and the test split is the
``round(split_test * O)`` objects (half up) that rank lowest by
``seed_for(Stream.SPLIT, root_seed, id)`` (ties, which need a 63-bit collision, broken by id), so
the same source and seed always hold out the same objects, as the GoNet paper holds out 112 of
8,872 by object.

A grasp file (or its mesh) that cannot be read is still planned, as an object that fails at
stage ``"plan"``: its row in the store keeps the id, the category and, when the Acronym file
name carries it (``<Category>_<hash>_<scale>``), the scale; its ``mesh_sha256`` is empty.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

from acbins.errors import SourceError
from acbins.seeds import Stream, object_seed, seed_for
from acbins.sources.acronym import read_grasp_file
from acbins.sources.folder import list_grasp_files, object_id, sha256_file
from acbins.store.schema import SourceInfo
from acbins.store.writer import ObjectEntry

PLAN_STAGE = "plan"
SOURCE_KIND = "acronym"


@dataclass(frozen=True)
class ObjectInputs:
    """What inspecting one grasp file found: its id, category, scale and grasp count, the
    absolute paths and SHA-256 of the grasp file and its mesh, or the error that stopped it.
    Empty strings stand for what could not be read."""

    grasp_path: str
    id: str
    category: str
    scale: float
    n_grasps: int
    grasp_sha256: str
    mesh_path: str
    mesh_sha256: str
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class PlannedObject(ObjectInputs):
    """An object of the plan: its inputs plus its store ``index``, per-object ``seed`` and
    ``split`` (``"train"`` or ``"test"``)."""

    index: int = -1
    seed: int = 0
    split: str = "train"

    def entry(self) -> ObjectEntry:
        """The object's row of the store's object table."""
        return ObjectEntry(self.id, self.category, self.mesh_sha256, self.split, self.scale)


@dataclass(frozen=True)
class Plan:
    """The planned objects of a source, in store order (sorted by grasp file name)."""

    source: Path
    seed: int
    split_test: float
    objects: tuple[PlannedObject, ...]

    def __len__(self) -> int:
        return len(self.objects)

    @property
    def failed(self) -> list[PlannedObject]:
        """Objects whose inputs could not be read (they fail at stage ``"plan"``)."""
        return [o for o in self.objects if not o.ok]

    def entries(self) -> list[ObjectEntry]:
        return [o.entry() for o in self.objects]

    def content_sha256(self) -> str:
        """SHA-256 over every object's file name, grasp file hash, mesh file and mesh hash: it
        changes when any input of the source changes."""
        h = hashlib.sha256()
        for o in self.objects:
            line = "\x1f".join(
                (Path(o.grasp_path).name, o.grasp_sha256, Path(o.mesh_path).name, o.mesh_sha256)
            )
            h.update(line.encode() + b"\n")
        return h.hexdigest()

    def source_info(self) -> SourceInfo:
        return SourceInfo(
            path=str(self.source),
            n_files=len(self.objects),
            content_sha256=self.content_sha256(),
            kind=SOURCE_KIND,
        )


def scale_from_id(oid: str) -> float:
    """The scale in an Acronym id ``<Category>_<hash>_<scale>``, or 1.0 when it has none
    (used only for objects whose grasp file cannot be read)."""
    try:
        s = float(oid.rsplit("_", 1)[1])
    except (IndexError, ValueError):
        return 1.0
    return s if math.isfinite(s) and s > 0 else 1.0


def inspect_object(grasp_path: str | Path, allow_outside: bool = False) -> ObjectInputs:
    """Read one grasp file's metadata and hash it and its mesh (paths made absolute). A mesh
    outside the source folder is refused unless ``allow_outside``
    (:func:`acbins.sources.acronym.check_mesh_file`).

    Never raises for a bad file: the error (``"<path>: <reason>"``) is returned in ``error``.
    """
    path = Path(os.path.abspath(grasp_path))
    oid = object_id(path)
    inputs = ObjectInputs(
        grasp_path=str(path),
        id=oid,
        category=oid.split("_", 1)[0],
        scale=scale_from_id(oid),
        n_grasps=0,
        grasp_sha256="",
        mesh_path="",
        mesh_sha256="",
    )
    try:
        if not path.is_file():
            what = "a folder" if path.is_dir() else "missing (a broken link?)"
            raise SourceError(path, f"is {what}, not a grasp file")
        grasp_sha = sha256_file(path)
        inputs = replace(inputs, grasp_sha256=grasp_sha)
        gf = read_grasp_file(path, allow_outside=allow_outside)
        inputs = replace(
            inputs,
            category=gf.category,
            scale=gf.scale,
            n_grasps=gf.n_grasps,
            mesh_path=str(gf.mesh_path),
        )
        if gf.n_grasps == 0:
            raise SourceError(path, "grasp file holds no grasps")
        if not gf.mesh_path.is_file():  # say so, rather than "cannot read file to hash it"
            what = "is not a file" if gf.mesh_path.exists() else "does not exist"
            raise SourceError(
                gf.mesh_path, f"mesh file {what} (mesh {gf.mesh_file!r} named by {path})"
            )
        return replace(inputs, mesh_sha256=sha256_file(gf.mesh_path))
    except Exception as exc:  # one bad file must not stop the plan of the others
        msg = str(exc) if isinstance(exc, SourceError) else f"{type(exc).__name__}: {exc}"
        return replace(inputs, mesh_sha256="", error=msg)


def assign_splits(ids: Sequence[str], root_seed: int, split_test: float) -> list[str]:
    """``"test"`` for the ``round(split_test * len(ids))`` ids (half up) ranked lowest by
    ``seed_for(Stream.SPLIT, root_seed, id)``, ``"train"`` for the others; in the order given."""
    if not 0.0 <= split_test <= 1.0:
        raise ValueError(f"split_test must be in [0, 1], got {split_test}")
    n_test = math.floor(split_test * len(ids) + 0.5)
    ranked = sorted(ids, key=lambda i: (seed_for(Stream.SPLIT, root_seed, i), i))
    test = set(ranked[:n_test])
    return ["test" if i in test else "train" for i in ids]


def empty_split_warning(splits: Sequence[str], split_test: float) -> str | None:
    """A sentence when ``split_test`` strictly between 0 and 1 left one split empty (too few
    objects for the fraction), else None: a test split with no object means evaluation has
    nothing held out, and training validates on nothing unseen."""
    if not 0.0 < split_test < 1.0 or not splits:
        return None
    n_test = sum(s == "test" for s in splits)
    empty = "test" if n_test == 0 else "train" if n_test == len(splits) else None
    if empty is None:
        return None
    return (
        f"--split-test {split_test:g} of {len(splits)} object{'s' * (len(splits) != 1)} puts "
        f"no object in the {empty} split; give a fraction that holds at least one out, or "
        f"--split-test {0 if empty == 'test' else 1} to say so, or make a split later with "
        "`acbins split`"
    )


def make_plan(
    source: str | Path, inputs: Iterable[ObjectInputs], root_seed: int, split_test: float
) -> Plan:
    """Assemble a :class:`Plan` from inspected inputs (any order): store order is by grasp file
    name, as :func:`acbins.sources.folder.list_grasp_files` lists them."""
    items = sorted(inputs, key=lambda o: Path(o.grasp_path).name)
    splits = assign_splits([o.id for o in items], root_seed, split_test)
    planned = tuple(
        PlannedObject(
            **{f: getattr(o, f) for f in ObjectInputs.__dataclass_fields__},
            index=k,
            seed=object_seed(root_seed, o.id),
            split=split,
        )
        for k, (o, split) in enumerate(zip(items, splits, strict=True))
    )
    return Plan(Path(os.path.abspath(source)), int(root_seed), float(split_test), planned)


Mapper = Callable[[Callable[[str], ObjectInputs], list[str]], Iterable[ObjectInputs]]


def plan_source(
    source: str | Path,
    root_seed: int = 0,
    split_test: float = 0.1,
    *,
    mapper: Mapper | None = None,
    allow_outside: bool = False,
) -> Plan:
    """Plan every grasp file of an Acronym-style folder. ``mapper(fn, paths)`` runs
    :func:`inspect_object` over the paths (default: the builtin ``map``, in this process; the
    engine passes one that runs on the Dask workers). Raises :class:`SourceError` when the
    folder itself is unusable (missing, no ``grasps/``, no grasp files)."""
    # absolute here, on the driver: a worker elsewhere would resolve a relative path against
    # its own working directory
    paths = [os.path.abspath(p) for p in list_grasp_files(source)]
    run = mapper or (lambda fn, xs: map(fn, xs))
    inspect = partial(inspect_object, allow_outside=True) if allow_outside else inspect_object
    return make_plan(source, run(inspect, paths), root_seed, split_test)
