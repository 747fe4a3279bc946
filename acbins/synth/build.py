"""Write an Acronym-style source folder of built-in or user objects, with oracle-labelled grasps.

The folder it writes is read exactly like Acronym (:mod:`acbins.sources.acronym`)::

    OUT/grasps/<Category>_<hash>_<scale>.h5
    OUT/meshes/<Category>/<hash>.obj

``<hash>`` is the first 32 hex digits of the SHA-256 of the OBJ file's bytes (ShapeNetSem ids
are 32 hex digits too), so the same mesh at two scales shares one mesh file, as in Acronym.
``<scale>`` is ``repr(scale)``; built-in meshes are written in metres with scale 1.0; user meshes
are written in their own units with the ``--scale`` that turns them into metres (Acronym's
``object/scale``). The OBJ holds vertices and faces only, with a fixed header and 8 decimals, so
the same input gives the same bytes.

Grasps: ``grasps`` candidates per object (2000, like Acronym) from
:func:`acbins.grasps.antipodal.sample_candidates`, antipodal ones screened for a collision-free
roll, each labelled by :class:`acbins.grasps.oracle.GraspOracle` on the mesh as read back from
the written file with its scale, i.e. exactly the mesh the pipeline will load. The order is
shuffled so that no prefix of a file is biased toward one kind of candidate. The object's
random generator comes from ``(seed, mesh hash)``: a file does not depend on which other
objects were built or in which order.

``judge="physics"`` labels the same candidates with the MuJoCo shake test instead
(:func:`acbins.grasps.judges.make_judge`; the candidates are still screened by the oracle's
collision check). The labels are named for their judge, never FleX's (DESIGN.md):
``grasps/qualities/oracle/`` or ``grasps/qualities/mujoco/``, with the judge and its parameters
recorded in the group's attributes (:func:`acbins.sources.acronym.write_grasp_file`).

A failure of one object (unreadable mesh, no faces, ...) is recorded with its error and the
others go on.
"""

from __future__ import annotations

import hashlib
import re
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from acbins.errors import SourceError, UsageError
from acbins.grasps.antipodal import SOURCE_NAMES, CandidateMix, sample_candidates
from acbins.grasps.judges import QUALITY, check_available, make_judge
from acbins.grasps.oracle import GraspOracle, Reason
from acbins.outputs import refuse_overlap
from acbins.seeds import Stream, rng_for
from acbins.sources.acronym import refuse_non_finite, write_grasp_file
from acbins.sources.folder import GRASP_DIR, MESH_DIR
from acbins.synth.shapes import builtin_object

# Acronym's object/density (kg/m^3) (REFERENCES.md, ACRONYM). object/friction is the friction
# coefficient the oracle labelled with (Acronym stores FleX's 1.0).
DENSITY = 150.0
DEFAULT_GRASPS = 2000
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
OBJ_HEADER = "acbins synth"
OBJ_DIGITS = 8
HASH_LENGTH = 32
# Largest extent (m, after scale) of a mesh synth accepts: outside it the scale is wrong (the
# Panda opens 8 cm; Acronym's objects are ~2 cm to ~1 m).
MIN_SIZE, MAX_SIZE = 0.005, 5.0


@dataclass(frozen=True)
class ObjectReport:
    """One object written: its id (grasp file stem), category, grasp count, the oracle's
    success fraction over all its grasps and per candidate kind, and the seconds it took."""

    id: str
    category: str
    n_grasps: int
    success_fraction: float
    seconds: float
    source: str  # "builtin:<index>" or the user mesh path
    watertight: bool
    by_kind: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Failure:
    """One object that could not be written: what it was and why."""

    object: str
    error: str


@dataclass
class SynthReport:
    """What :func:`synth_folder` did: the objects written and the failures, in input order."""

    out: Path
    objects: list[ObjectReport] = field(default_factory=list)
    failures: list[Failure] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def success_fractions(self) -> np.ndarray:
        return np.array([o.success_fraction for o in self.objects], dtype=np.float64)

    def as_dict(self) -> dict:
        return {
            "out": str(self.out),
            "objects": [asdict(o) for o in self.objects],
            "failures": [asdict(f) for f in self.failures],
        }


# progress(done, total, the object's report or failure)
Progress = Callable[[int, int, ObjectReport | Failure], None]


@dataclass(frozen=True)
class _Job:
    """One object to build: a name for messages and a loader giving (category, mesh, scale)."""

    name: str
    load: Callable[[], tuple[str, trimesh.Trimesh, float]]


def synth_folder(
    out: str | Path,
    *,
    objects: int = 20,
    seed: int = 0,
    meshes: str | Path | None = None,
    scale: float = 1.0,
    grasps: int = DEFAULT_GRASPS,
    overwrite: bool = False,
    mix: CandidateMix | None = None,
    progress: Progress | None = None,
    judge: str = "oracle",
) -> SynthReport:
    """Write ``out/grasps/*.h5`` and ``out/meshes/<Category>/<hash>.obj`` (see the module
    docstring) and return the report.

    Without ``meshes``: ``objects`` built-in objects of ``seed`` (metres, scale 1.0). With
    ``meshes``: every mesh file under that folder (``objects`` is ignored), in the user's units
    times ``scale``; the category is the parent folder's name, or the file stem for files
    directly in ``meshes``. Raises ``FileExistsError`` when ``out`` already holds ``grasps/``
    or ``meshes/`` content and ``overwrite`` is false; with ``overwrite`` those two folders
    (only those) are replaced. Raises :class:`SourceError` when ``meshes`` holds no mesh file.
    """
    out = Path(out)
    check_available(judge)  # JudgeUnavailable before anything is written
    if grasps < 1:
        raise UsageError(f"grasps must be >= 1, got {grasps}")
    if seed < 0:
        raise UsageError(f"seed must be >= 0, got {seed}")
    if not (np.isfinite(scale) and scale > 0):
        raise UsageError(f"scale must be a finite number > 0, got {scale}")
    if meshes is None:
        if objects < 1:
            raise UsageError(f"objects must be >= 1, got {objects}")
        jobs = [_builtin_job(i, seed) for i in range(objects)]
    else:
        # the two folders written (and, with overwrite, emptied) must not hold the meshes read
        refuse_overlap([out / GRASP_DIR, out / MESH_DIR], [meshes], what="synth output")
        jobs = [_mesh_job(p, Path(meshes), scale) for p in find_meshes(meshes)]
    _prepare(out, overwrite)

    report = SynthReport(out=out)
    written: dict[str, str] = {}  # object id -> job name, to catch duplicate meshes
    for done, job in enumerate(jobs, start=1):
        item: ObjectReport | Failure
        try:
            item = _synth_object(out, job, seed=seed, grasps=grasps, mix=mix, taken=written,
                                 judge=judge)
            report.objects.append(item)
            written[item.id] = job.name
        except Exception as exc:  # one bad object must not stop the others
            item = Failure(object=job.name, error=_describe(exc))
            report.failures.append(item)
        if progress is not None:
            progress(done, len(jobs), item)
    return report


def _synth_object(
    out: Path,
    job: _Job,
    *,
    seed: int,
    grasps: int,
    mix: CandidateMix | None = None,
    taken: dict[str, str] | None = None,
    judge: str = "oracle",
) -> ObjectReport:
    """Build one object: write its mesh and its grasp file under ``out``; see the module
    docstring."""
    start = time.perf_counter()
    category, mesh, scale = job.load()
    size = float(mesh.extents.max()) * scale
    if not MIN_SIZE <= size <= MAX_SIZE:  # a wrong --scale: say so, not "0% success"
        raise ValueError(
            f"the mesh is {size:.3g} m across with scale {scale!r}: graspable objects are "
            f"{MIN_SIZE:g}-{MAX_SIZE:g} m; is --scale right (0.001 for millimetres, 0.01 for "
            "centimetres)?"
        )
    data = obj_bytes(mesh)
    digest = hashlib.sha256(data).hexdigest()[:HASH_LENGTH]
    oid = f"{category}_{digest}_{scale!r}"
    if taken and oid in taken:
        raise ValueError(f"same mesh, category and scale as {taken[oid]} (object id {oid})")
    mesh_file = f"{MESH_DIR}/{category}/{digest}.obj"
    mesh_path = out / mesh_file
    mesh_path.parent.mkdir(parents=True, exist_ok=True)
    if not mesh_path.exists() or mesh_path.read_bytes() != data:
        _write_atomic(mesh_path, data)

    # label on the mesh the pipeline will see: the file as read back, scaled
    obj_mesh = trimesh.load(mesh_path, force="mesh", process=True)
    obj_mesh.apply_scale(scale)
    oracle = GraspOracle(obj_mesh)
    rng = rng_for(Stream.SYNTH_GRASPS, seed, digest)

    def collision_free(poses: np.ndarray) -> np.ndarray:
        return oracle.evaluate(poses).reason != Reason.COLLISION

    cand = sample_candidates(obj_mesh, grasps, rng, mix, screen=collision_free)
    order = rng.permutation(len(cand))
    poses, kind = cand.poses[order], cand.source[order]
    info = object_info(obj_mesh, friction=oracle.friction)
    quality, params = judge_record(judge, oracle)
    judged = make_judge(judge, obj_mesh, object_info=info, oracle=oracle).judge(poses)
    if judged.error:
        raise ValueError(f"{judge} judge: {judged.error}")
    success = judged.success

    write_grasp_file(
        out / GRASP_DIR / f"{oid}.h5",
        poses,
        success,
        mesh_file,
        scale,
        object_info=info,
        judge=quality,
        judge_parameters=params,
    )
    by_kind = {
        name: float(success[kind == k].mean())
        for k, name in enumerate(SOURCE_NAMES)
        if (kind == k).any()
    }
    return ObjectReport(
        id=oid,
        category=category,
        n_grasps=len(poses),
        success_fraction=float(success.mean()),
        seconds=time.perf_counter() - start,
        source=job.name,
        watertight=bool(obj_mesh.is_watertight),
        by_kind=by_kind,
    )




def judge_record(judge: str, oracle: GraspOracle) -> tuple[str, dict]:
    """The quality group name of ``judge``'s labels and the parameters recorded beside them
    (the oracle's friction and opening; the physics judge's scene, shake and decomposition
    defaults, as ``acbins relabel`` records them), with the code version."""
    import acbins

    params: dict = {"code_version": acbins.__version__, "writer": "acbins synth"}
    if judge == "physics":
        from acbins.sim.decompose import DEFAULT_MAX_PIECES, DEFAULT_THRESHOLD
        from acbins.sim.model import SceneParams
        from acbins.sim.protocol import ShakeParams

        params.update(scene=asdict(SceneParams()), shake=asdict(ShakeParams()),
                      coacd={"threshold": DEFAULT_THRESHOLD, "max_pieces": DEFAULT_MAX_PIECES})
    else:
        params.update(friction=oracle.friction, opening=oracle.opening,
                      min_width=oracle.min_width)
    return QUALITY[judge], params


def object_info(mesh: trimesh.Trimesh, friction: float) -> dict[str, np.ndarray | float]:
    """Acronym's ``object/`` properties of a mesh in metres: ``com`` (m), ``inertia`` (kg m^2,
    about the centre of mass, object axes), ``mass`` (kg), ``volume`` (m^3), ``density``
    (kg/m^3, 150 as Acronym) and ``friction`` (as given). A mesh that is not watertight has no
    volume of its own; its convex hull stands in for it."""
    solid = mesh if mesh.is_watertight and mesh.volume > 0 else mesh.convex_hull
    solid = solid.copy()
    solid.density = DENSITY
    return {
        "com": np.asarray(solid.center_mass, dtype=np.float64),
        "inertia": np.asarray(solid.moment_inertia, dtype=np.float64),
        "mass": float(solid.mass),
        "volume": float(solid.volume),
        "density": DENSITY,
        "friction": float(friction),
    }


def obj_bytes(mesh: trimesh.Trimesh) -> bytes:
    """The mesh as OBJ text: a fixed header, vertices with ``OBJ_DIGITS`` decimals, faces; no
    normals, colours, materials or object names, so the same geometry always gives the same
    bytes."""
    # a bare copy: trimesh writes the source file's name (metadata) as an "o" line otherwise
    bare = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    text = trimesh.exchange.obj.export_obj(
        bare,
        include_normals=False,
        include_color=False,
        include_texture=False,
        digits=OBJ_DIGITS,
        header=OBJ_HEADER,
    )
    return text.encode("utf-8")


def find_meshes(root: str | Path) -> list[Path]:
    """The mesh files (:data:`MESH_SUFFIXES`) under ``root``, recursively, sorted by their
    path relative to ``root``; hidden files are skipped. Raises :class:`SourceError` when the
    folder is missing or holds none."""
    root = Path(root)
    if not root.is_dir():
        raise SourceError(root, "mesh folder does not exist or is not a folder")
    files = sorted(
        (
            p
            for p in root.rglob("*")
            if p.is_file() and p.suffix.lower() in MESH_SUFFIXES and not p.name.startswith(".")
        ),
        key=lambda p: p.relative_to(root).as_posix(),
    )
    if not files:
        raise SourceError(root, f"no mesh files ({', '.join(MESH_SUFFIXES)}) in the folder")
    return files


def category_name(text: str) -> str:
    """A category for Acronym file names from a folder name or file stem: CamelCase letters
    and digits only (``"coffee_mug"`` -> ``"CoffeeMug"``), ``"Object"`` when nothing is left."""
    parts = re.split(r"[^0-9A-Za-z]+", text)
    name = "".join(p[:1].upper() + p[1:] for p in parts if p)
    return name or "Object"


def mesh_category(path: Path, root: Path) -> str:
    """The category of a user mesh: its parent folder's name, or its stem when it sits
    directly in ``root``."""
    return category_name(path.stem if path.parent == root else path.parent.name)


def load_user_mesh(path: str | Path) -> trimesh.Trimesh:
    """A user's mesh file as one triangle mesh (a scene's geometries concatenated), in its own
    units. Raises :class:`SourceError` naming the file when it cannot be read or is empty."""
    path = Path(path)
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh's loaders raise anything from ValueError to ImportError
        raise SourceError(path, f"unreadable mesh ({type(exc).__name__}: {exc})") from exc
    if isinstance(mesh, trimesh.Trimesh):  # processing would drop NaN vertices silently
        refuse_non_finite(mesh, path)
        mesh.process()
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise SourceError(path, "not a triangle mesh with faces")
    if not np.isfinite(mesh.vertices).all():
        raise SourceError(path, "mesh has non-finite vertices")
    return mesh


# --- helpers ------------------------------------------------------------------------------------


def _builtin_job(index: int, seed: int) -> _Job:
    def load() -> tuple[str, trimesh.Trimesh, float]:
        obj = builtin_object(index, seed)
        return obj.category, obj.mesh, 1.0

    return _Job(name=f"builtin:{index}", load=load)


def _mesh_job(path: Path, root: Path, scale: float) -> _Job:
    def load() -> tuple[str, trimesh.Trimesh, float]:
        return mesh_category(path, root), load_user_mesh(path), float(scale)

    return _Job(name=str(path), load=load)


def _prepare(out: Path, overwrite: bool) -> None:
    """Make ``out``; refuse (or, with ``overwrite``, clear) existing grasps/ and meshes/."""
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"{out}: exists and is not a folder")
    used: Sequence[Path] = [
        d for d in (out / GRASP_DIR, out / MESH_DIR) if d.exists() and any(d.iterdir())
    ]
    if used and not overwrite:
        names = ", ".join(f"{d.name}/" for d in used)
        raise FileExistsError(f"{out}: already holds {names}; pass overwrite to replace them")
    if used:
        foreign = not_synth_output(out)
        if foreign:  # overwrite replaces what synth wrote, never a user's (or Acronym's) files
            more = " ..." if len(foreign) > 3 else ""
            raise FileExistsError(
                f"{out}: overwrite replaces only what acbins synth wrote, but it also holds "
                f"{', '.join(foreign[:3])}{more}; refusing to delete them"
            )
    for d in used:
        shutil.rmtree(d)
    (out / GRASP_DIR).mkdir(parents=True, exist_ok=True)
    (out / MESH_DIR).mkdir(parents=True, exist_ok=True)


_SYNTH_GRASP_FILE = re.compile(rf"^(.+)_([0-9a-f]{{{HASH_LENGTH}}})_(.+)\.h5$")


def not_synth_output(out: Path) -> list[str]:
    """Files under ``out/grasps`` and ``out/meshes`` that ``synth`` did not write (relative
    paths, sorted): synth's meshes are ``meshes/<Category>/<hash>.obj`` opening with the
    ``# acbins synth`` header, its grasp files ``grasps/<Category>_<hash>_<scale>.h5`` naming
    one of those meshes by category and hash. Read: only each mesh's first line."""
    bad: list[str] = []
    mine: set[tuple[str, str]] = set()
    head = f"# {OBJ_HEADER}".encode()
    for p in sorted((out / MESH_DIR).rglob("*")):
        if p.is_dir() and not p.is_symlink():
            continue
        rel = p.relative_to(out / MESH_DIR)
        try:
            with open(p, "rb") as f:
                ok = len(rel.parts) == 2 and p.suffix == ".obj" and f.read(len(head)) == head
        except OSError:
            ok = False
        if ok and not p.is_symlink():
            mine.add((rel.parts[0], p.stem))
        else:
            bad.append(f"{MESH_DIR}/{rel}")
    for p in sorted((out / GRASP_DIR).rglob("*")):
        if p.is_dir() and not p.is_symlink():
            continue
        rel = p.relative_to(out / GRASP_DIR)
        m = _SYNTH_GRASP_FILE.match(p.name) if len(rel.parts) == 1 else None
        if m is None or (m.group(1), m.group(2)) not in mine or p.is_symlink():
            bad.append(f"{GRASP_DIR}/{rel}")
    return bad


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    tmp.replace(path)


def _describe(exc: BaseException) -> str:
    return str(exc) if isinstance(exc, SourceError) else f"{type(exc).__name__}: {exc}"
