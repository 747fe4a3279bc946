"""Acronym grasp files: read (HDF5 and the older JSON), validate, write, and load their meshes.

Format (Eppner et al., ICRA 2021, NVlabs/acronym; see shared REFERENCES.md, ACRONYM): an HDF5
file ``<Category>_<hash>_<scale>.h5`` with ``grasps/transforms`` f8 (G, 4, 4) in the object
frame (the mesh frame after ``object/scale``), ``grasps/qualities/flex/object_in_gripper`` i8
(G,), the FleX quality arrays beside it, ``gripper/type`` and ``gripper/configuration``,
``object/file`` (bytes, relative to the folder holding ``meshes/``), ``object/scale`` and the
object's physical properties. No attributes. The older JSON files hold ``object``,
``object_scale``, ``transforms`` and ``quality_flex_object_in_gripper``.

Labels are named for who made them (DESIGN.md): ``flex`` is Acronym's (FleX) and only
Acronym's; files acbins writes with its own labels (``acbins synth``) hold them under
``grasps/qualities/<judge>/`` (``oracle``, ``mujoco``), with the group's attributes ``judge``
and ``parameters`` (JSON) and the file's attribute ``success_quality`` naming that group. The
reader takes a file's labels from ``flex`` where it has them, else from the group the file
names (or its only one), and says which (:attr:`GraspFile.quality`). Files ``acbins synth``
wrote before kept their labels under ``flex``: :func:`legacy_synth_note` recognises them and
gives the one-line command that renames the group (:mod:`acbins.synth.migrate`).

Everything wrong with a file is reported as :class:`acbins.errors.SourceError` naming the file
and the problem.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import trimesh

from acbins.errors import SourceError
from acbins.se3 import rigidity_error
from acbins.sources.folder import GRASP_DIR, object_id

# HDF5 keys of Acronym's layout.
TRANSFORMS_KEY = "grasps/transforms"
QUALITIES_GROUP = "grasps/qualities/flex"
SUCCESS_NAME = "object_in_gripper"
SUCCESS_KEY = f"{QUALITIES_GROUP}/{SUCCESS_NAME}"
MESH_FILE_KEY = "object/file"
SCALE_KEY = "object/scale"
OBJECT_GROUP = "object"
GRIPPER_GROUP = "gripper"

# Keys of the older JSON format.
JSON_MESH_FILE_KEY = "object"
JSON_SCALE_KEY = "object_scale"
JSON_TRANSFORMS_KEY = "transforms"
JSON_QUALITY_PREFIX = "quality_flex_"
JSON_SUCCESS_KEY = JSON_QUALITY_PREFIX + SUCCESS_NAME

# Acronym's own transforms are rigid to ~1e-10; the older JSON files were written with fewer
# digits, so the tolerance is loose enough for those and tight enough to catch a scaled or
# sheared matrix.
RIGID_ATOL = 1e-4

# What Acronym ships for the Franka Panda: 0.04 m opening per finger.
DEFAULT_GRIPPER_TYPE = "panda"
DEFAULT_GRIPPER_CONFIGURATION = (0.04,)


@dataclass(frozen=True, eq=False)
class GraspFile:
    """One Acronym grasp file, validated.

    ``transforms`` are grasp poses (G, 4, 4) float64 in the object frame (metres; the mesh frame
    after ``scale`` is applied); ``success`` (G,) is ``object_in_gripper == 1``. ``mesh_file``
    is ``object/file`` as stored (relative to ``root``, the folder holding ``meshes/``) and
    ``mesh_path`` the absolute path it resolves to.
    """

    path: Path
    id: str
    category: str
    mesh_file: str
    mesh_path: Path
    scale: float
    transforms: np.ndarray
    success: np.ndarray
    qualities: dict[str, np.ndarray] = field(default_factory=dict)
    object_info: dict[str, Any] = field(default_factory=dict)
    gripper: dict[str, Any] = field(default_factory=dict)
    quality: str = "flex"  # the quality group ``success`` (and ``qualities``) come from
    judge_parameters: dict[str, Any] = field(default_factory=dict)  # as recorded by acbins

    @property
    def n_grasps(self) -> int:
        return int(self.transforms.shape[0])


@dataclass
class _Raw:
    """What a reader found, before validation, with the key names of the file's format."""

    transforms: np.ndarray
    labels: np.ndarray
    qualities: dict[str, np.ndarray]
    mesh_file: str
    scale: np.ndarray
    object_info: dict[str, Any]
    gripper: dict[str, Any]
    transforms_key: str
    labels_key: str
    scale_key: str
    quality_key: Callable[[str], str]  # quality name -> its key in the file, for messages
    quality: str = "flex"
    judge_parameters: dict[str, Any] = field(default_factory=dict)


def default_root(path: str | Path) -> Path:
    """The source root a grasp file's ``object/file`` is relative to: the grandparent of the
    file when it sits in ``<root>/grasps/``, else the folder holding the file."""
    path = Path(path)
    return path.parent.parent if path.parent.name == GRASP_DIR else path.parent


def read_grasp_file(
    path: str | Path, root: str | Path | None = None, *, allow_outside: bool = False
) -> GraspFile:
    """Read and validate an Acronym grasp file (``.h5``/``.hdf5`` or the older ``.json``).

    ``root`` is the folder that ``object/file`` is relative to; by default
    :func:`default_root` (``<root>/grasps/<file>`` gives ``<root>``, otherwise the file's own
    folder). The mesh itself is not opened here (see :func:`load_mesh`).
    ``object/file`` must stay inside ``root``: an absolute path, a ``..`` part, or a symlink
    that resolves outside it is refused unless ``allow_outside`` (:func:`check_mesh_file`).
    Raises :class:`SourceError` naming the file and what is wrong with it.
    """
    path = Path(path)
    if not path.exists():
        raise SourceError(path, "grasp file does not exist")
    if not path.is_file():
        raise SourceError(path, "grasp file is not a regular file")
    suffix = path.suffix.lower()
    try:
        if suffix in (".h5", ".hdf5"):
            raw = _read_h5(path)
        elif suffix == ".json":
            raw = _read_json(path)
        else:
            raise SourceError(
                path, f"unsupported grasp file suffix {path.suffix!r} (expected .h5 or .json)"
            )
    except SourceError:
        raise
    except Exception as exc:  # h5py/numpy raise many kinds; the user needs file + cause
        raise SourceError(path, f"cannot read grasp file ({type(exc).__name__}: {exc})") from exc
    root = default_root(path) if root is None else Path(root)
    return _validate(path, raw, root, allow_outside)


def _decode(value: Any) -> Any:
    """Bytes/0-d string arrays to ``str``; anything else unchanged."""
    if isinstance(value, np.ndarray) and value.dtype.kind in "OSU" and value.size == 1:
        value = value.reshape(-1)[0]
    if isinstance(value, bytes | np.bytes_):
        return bytes(value).decode("utf-8")
    if isinstance(value, np.str_):
        return str(value)
    return value


def _plain(value: Any) -> Any:
    """A dataset's value as the reader returns it: ``str``, a Python number for 0-d numbers,
    else a numpy array."""
    value = _decode(value)
    if isinstance(value, str):
        return value
    arr = np.asarray(value)
    return arr.item() if arr.ndim == 0 else arr


def _h5_get(path: Path, f: h5py.File, key: str) -> Any:
    obj = f.get(key)
    if obj is None:
        raise SourceError(path, f"missing key '{key}'")
    if not isinstance(obj, h5py.Dataset):
        raise SourceError(path, f"'{key}' is a group, expected a dataset")
    return obj[()]


def _h5_datasets(f: h5py.File, key: str) -> dict[str, Any]:
    """The datasets directly under group ``key`` (empty when it is absent), sorted by name."""
    group = f.get(key)
    if not isinstance(group, h5py.Group):
        return {}
    return {
        name: group[name][()] for name in sorted(group) if isinstance(group.get(name), h5py.Dataset)
    }


def _open_h5(path: Path) -> h5py.File:
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        msg = str(exc)
        if "truncated" in msg:
            why = "truncated HDF5 file"
        elif "signature" in msg:
            why = "not an HDF5 file"
        else:
            why = "unreadable HDF5 file"
        raise SourceError(path, f"{why} ({msg})") from exc


QUALITIES_ROOT = "grasps/qualities"
SUCCESS_QUALITY_ATTR = "success_quality"  # file attribute: the group acbins' labels are in


def _labelled_quality(path: Path, f: h5py.File) -> str:
    """The quality group whose ``object_in_gripper`` are the file's labels: ``flex`` where it
    has one (Acronym's), else the one the file's ``success_quality`` attribute names, else its
    only group with labels; without any, the Acronym key is reported missing."""
    if SUCCESS_KEY in f:
        return "flex"
    named = _decode(f.attrs.get(SUCCESS_QUALITY_ATTR))
    groups = f.get(QUALITIES_ROOT)
    have = sorted(n for n in groups if f"{n}/{SUCCESS_NAME}" in groups) if isinstance(
        groups, h5py.Group) else []
    if isinstance(named, str) and named in have:
        return named
    if len(have) == 1:
        return have[0]
    if not have:
        raise SourceError(path, f"missing key '{SUCCESS_KEY}'")
    raise SourceError(path, f"no '{SUCCESS_KEY}' and several qualities ({', '.join(have)}) "
                      "without one named as the file's labels; refusing to guess")


def _read_h5(path: Path) -> _Raw:
    with _open_h5(path) as f:
        transforms = _h5_get(path, f, TRANSFORMS_KEY)
        quality = _labelled_quality(path, f)
        group = f"{QUALITIES_ROOT}/{quality}"
        labels = _h5_get(path, f, f"{group}/{SUCCESS_NAME}")
        params = _decode(f[group].attrs.get("parameters", "{}"))
        try:
            judge_parameters = json.loads(params) if isinstance(params, str) else {}
        except ValueError:
            judge_parameters = {}
        mesh_file = _decode(_h5_get(path, f, MESH_FILE_KEY))
        scale = _h5_get(path, f, SCALE_KEY)
        qualities = {k: np.asarray(v) for k, v in _h5_datasets(f, group).items()}
        object_info = {
            k: _plain(v)
            for k, v in _h5_datasets(f, OBJECT_GROUP).items()
            if k not in ("file", "scale")
        }
        gripper = {k: _plain(v) for k, v in _h5_datasets(f, GRIPPER_GROUP).items()}
    return _Raw(
        transforms=np.asarray(transforms),
        labels=np.asarray(labels),
        qualities=qualities,
        mesh_file=mesh_file,
        scale=np.asarray(scale),
        object_info=object_info,
        gripper=gripper,
        transforms_key=TRANSFORMS_KEY,
        labels_key=f"{group}/{SUCCESS_NAME}",
        scale_key=SCALE_KEY,
        quality_key=lambda name: f"{group}/{name}",
        quality=quality,
        judge_parameters=judge_parameters if isinstance(judge_parameters, dict) else {},
    )


def _read_json(path: Path) -> _Raw:
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SourceError(path, f"not a JSON file ({exc})") from exc
    if not isinstance(data, dict):
        raise SourceError(path, f"JSON top level is a {type(data).__name__}, expected an object")
    for key in (JSON_MESH_FILE_KEY, JSON_SCALE_KEY, JSON_TRANSFORMS_KEY, JSON_SUCCESS_KEY):
        if key not in data:
            raise SourceError(path, f"missing key '{key}'")

    def numeric(key: str) -> np.ndarray:
        try:
            arr = np.asarray(data[key], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise SourceError(path, f"'{key}' is not a numeric array ({exc})") from exc
        return arr

    qualities = {
        key[len(JSON_QUALITY_PREFIX) :]: numeric(key)
        for key in sorted(data)
        if key.startswith(JSON_QUALITY_PREFIX)
    }
    mesh_file = data[JSON_MESH_FILE_KEY]
    if not isinstance(mesh_file, str):
        raise SourceError(path, f"'{JSON_MESH_FILE_KEY}' must be a string, got {mesh_file!r}")
    return _Raw(
        transforms=numeric(JSON_TRANSFORMS_KEY),
        labels=qualities[SUCCESS_NAME],
        qualities=qualities,
        mesh_file=mesh_file,
        scale=numeric(JSON_SCALE_KEY),
        object_info={},
        gripper={},
        transforms_key=JSON_TRANSFORMS_KEY,
        labels_key=JSON_SUCCESS_KEY,
        scale_key=JSON_SCALE_KEY,
        quality_key=lambda name: JSON_QUALITY_PREFIX + name,
    )


def _check_transforms(path: str | Path, key: str, T: np.ndarray, exc: type[Exception]) -> None:
    """Shape (G, 4, 4), finite, rigid; raises ``exc`` (SourceError or ValueError)."""

    def fail(reason: str):
        return SourceError(path, reason) if exc is SourceError else exc(f"{path}: {reason}")

    if T.dtype.kind not in "fiu":
        raise fail(f"'{key}' has dtype {T.dtype}, expected numbers")
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise fail(f"'{key}' has shape {T.shape}, expected (G, 4, 4)")
    G = T.shape[0]
    bad = ~np.isfinite(T).all(axis=(1, 2))
    if bad.any():
        raise fail(
            f"'{key}': {int(bad.sum())} of {G} transforms are not finite "
            f"(first at index {int(np.argmax(bad))})"
        )
    err = rigidity_error(T)
    bad = err > RIGID_ATOL
    if bad.any():
        first = int(np.argmax(bad))
        raise fail(
            f"'{key}': {int(bad.sum())} of {G} transforms are not rigid "
            f"(first at index {first}, error {err[first]:.3g} > {RIGID_ATOL:g})"
        )


def check_mesh_file(path: Path, mesh_file: str, root: Path) -> None:
    """Refuse (:class:`SourceError`, naming the grasp file ``path``) an ``object/file`` that
    leaves the source folder ``root``: an absolute path, one with a ``..`` part, or one that
    resolves (through symlinks) to a file outside ``root``. A source is data from elsewhere:
    it must not make acbins read, hash and record files the user never gave it."""
    how = None
    parts = mesh_file.replace("\\", "/").split("/")
    if os.path.isabs(mesh_file) or mesh_file.startswith("\\"):
        how = "is an absolute path"
    elif ".." in parts:
        how = "contains '..'"
    else:
        real = Path(os.path.realpath(root / mesh_file))
        if not real.is_relative_to(os.path.realpath(root)):
            how = f"resolves through a symlink to {real}"
    if how is not None:
        raise SourceError(
            path,
            f"'{MESH_FILE_KEY}' {mesh_file!r} {how}, outside the source folder {root}; refused "
            "(a mesh must be inside the source; --allow-outside-source allows it)",
        )


def _validate(path: Path, raw: _Raw, root: Path, allow_outside: bool = False) -> GraspFile:
    T = raw.transforms
    _check_transforms(path, raw.transforms_key, T, SourceError)
    G = T.shape[0]

    labels = raw.labels
    if labels.dtype.kind not in "biuf":
        raise SourceError(path, f"'{raw.labels_key}' has dtype {labels.dtype}, expected numbers")
    if labels.ndim != 1 or labels.shape[0] != G:
        raise SourceError(
            path,
            f"'{raw.labels_key}' has shape {labels.shape}, expected ({G},): "
            f"one label per transform",
        )
    odd = (labels != 0) & (labels != 1)
    if odd.any():
        first = int(np.argmax(odd))
        raise SourceError(
            path,
            f"'{raw.labels_key}' must be 0 or 1; {int(odd.sum())} labels are not "
            f"(first at index {first}: {labels[first].item()!r})",
        )
    for name, values in raw.qualities.items():
        if values.ndim < 1 or values.shape[0] != G:
            raise SourceError(
                path,
                f"'{raw.quality_key(name)}' has shape {values.shape}, expected ({G}, ...): "
                f"one value per transform",
            )

    if raw.scale.size != 1 or raw.scale.dtype.kind not in "fiu":
        raise SourceError(path, f"'{raw.scale_key}' must be one number, got {raw.scale!r}")
    scale = float(raw.scale.reshape(-1)[0])
    if not (np.isfinite(scale) and scale > 0):
        raise SourceError(path, f"'{raw.scale_key}' must be a finite number > 0, got {scale!r}")

    mesh_file = raw.mesh_file
    if not isinstance(mesh_file, str):
        one = isinstance(mesh_file, np.generic | np.ndarray) and np.size(mesh_file) == 1
        got = np.asarray(mesh_file).reshape(-1)[0].item() if one else mesh_file
        raise SourceError(
            path,
            f"'{MESH_FILE_KEY}' must be the mesh's path as text, got {type(got).__name__} "
            f"{got!r}",
        )
    if not mesh_file.strip():
        raise SourceError(path, f"'{MESH_FILE_KEY}' (the mesh file) is empty")
    if not allow_outside:
        check_mesh_file(path, mesh_file, root)

    oid = object_id(path)
    return GraspFile(
        path=path,
        id=oid,
        category=oid.split("_", 1)[0],
        mesh_file=mesh_file,
        # abspath, not resolve(): normalise without following symlinks the user set up
        mesh_path=Path(os.path.abspath(root / mesh_file)),
        scale=scale,
        transforms=np.ascontiguousarray(T, dtype=np.float64),
        success=labels == 1,
        qualities=raw.qualities,
        object_info=raw.object_info,
        gripper=raw.gripper,
        quality=raw.quality,
        judge_parameters=raw.judge_parameters,
    )


def read_quality(grasp_file: GraspFile, name: str) -> np.ndarray:
    """Success labels ``(G,)`` bool of quality ``name``: ``grasps/qualities/<name>/
    object_in_gripper`` of the grasp file (``flex``: the validated ``grasp_file.success``).
    Raises :class:`SourceError` naming the file when that quality is absent or not 0/1 labels,
    one per grasp. A file whose labels are another judge's than ``flex`` (``acbins synth``'s)
    has no FleX labels: asked for ``flex``, it says whose labels it holds."""
    if name == grasp_file.quality:
        return grasp_file.success
    key = f"grasps/qualities/{name}/{SUCCESS_NAME}"
    if name == "flex":
        raise SourceError(grasp_file.path, f"has no FleX labels ({key}): its labels are "
                          f"'{grasp_file.quality}' (grasps/qualities/{grasp_file.quality}, "
                          f"written by acbins); use --quality {grasp_file.quality}")
    if grasp_file.path.suffix.lower() == ".json":
        raise SourceError(grasp_file.path, f"JSON grasp files hold only FleX labels, not {key}")
    try:
        with _open_h5(grasp_file.path) as f:
            if key not in f:
                raise SourceError(grasp_file.path, f"no quality {name!r} ({key} is missing)")
            labels = np.asarray(f[key][()])
    except SourceError:
        raise
    except Exception as exc:
        raise SourceError(grasp_file.path, f"cannot read {key} ({type(exc).__name__}: {exc})"
                          ) from exc
    if labels.shape != (grasp_file.n_grasps,) or not np.isin(labels, (0, 1)).all():
        raise SourceError(grasp_file.path, f"{key} must hold one 0/1 label per grasp "
                          f"({grasp_file.n_grasps}), got shape {labels.shape}")
    return labels == 1


def _load_trimesh(mesh_path: Path) -> Any:
    """``trimesh.load`` as one mesh, never re-centred, then processed (duplicate vertices
    merged) as ``process=True`` would. Text meshes of any encoding decode through
    charset-normalizer (a dependency). Loaded unprocessed first because trimesh's processing
    silently drops vertices that are NaN or inf, and their faces with them: such a mesh is
    refused instead (:func:`refuse_non_finite`)."""
    mesh = trimesh.load(mesh_path, force="mesh", process=False)
    if isinstance(mesh, trimesh.Trimesh):
        refuse_non_finite(mesh, mesh_path)
        mesh.process()
    return mesh


def refuse_non_finite(mesh: trimesh.Trimesh, path: str | Path, named: str = "") -> None:
    """Raise :class:`SourceError` when a vertex of the (unprocessed) ``mesh`` read from
    ``path`` is NaN or inf: rendering it would leave holes where its faces were."""
    bad = ~np.isfinite(np.asarray(mesh.vertices)).all(axis=1)
    if bad.any():
        first = int(np.argmax(bad))
        raise SourceError(
            path,
            f"mesh has {int(bad.sum())} vertices that are not finite numbers (NaN or inf; the "
            f"first is vertex {first + 1} of {len(bad)}): refusing it rather than render it "
            f"with holes{(' ' + named) if named else ''}",
        )


def load_mesh(grasp_file: GraspFile | str | Path) -> trimesh.Trimesh:
    """The object's mesh in the object frame: ``object/file`` loaded as one mesh (a scene's
    geometries concatenated) with ``object/scale`` applied, never re-centred (metres).

    A path is read with :func:`read_grasp_file` first. Raises :class:`SourceError` naming the
    mesh path and the grasp file when the mesh is missing, unreadable, or has no faces.
    """
    gf = grasp_file if isinstance(grasp_file, GraspFile) else read_grasp_file(grasp_file)
    mesh_path = gf.mesh_path
    named = f"(mesh {gf.mesh_file!r} named by {gf.path})"
    if not mesh_path.exists():
        raise SourceError(mesh_path, f"mesh file does not exist {named}")
    if not mesh_path.is_file():
        raise SourceError(mesh_path, f"mesh path is not a file {named}")
    try:
        mesh = _load_trimesh(mesh_path)
    except Exception as exc:  # trimesh's loaders raise anything from ValueError to ImportError
        raise SourceError(
            mesh_path, f"unreadable mesh ({type(exc).__name__}: {exc}) {named}"
        ) from exc
    if not isinstance(mesh, trimesh.Trimesh):
        raise SourceError(mesh_path, f"not a triangle mesh ({type(mesh).__name__}) {named}")
    if len(mesh.faces) == 0 or len(mesh.vertices) == 0:
        raise SourceError(mesh_path, f"mesh is empty: no faces {named}")
    if not np.isfinite(mesh.vertices).all():
        raise SourceError(mesh_path, f"mesh has non-finite vertices {named}")
    mesh.apply_scale(gf.scale)
    return mesh


# --- writing ----------------------------------------------------------------------------------


def _h5_value(value: Any) -> tuple[Any, Any]:
    """(data, dtype) for a dataset in Acronym's dtypes: strings as variable-length UTF-8,
    floats f8, integers and bools i8."""
    value = _decode(value)
    if isinstance(value, str):
        return value, h5py.string_dtype("utf-8")
    arr = np.asarray(value)
    if arr.dtype.kind in "biu":
        return arr.astype(np.int64), np.int64
    if arr.dtype.kind == "f":
        return arr.astype(np.float64), np.float64
    raise ValueError(f"cannot write a value of dtype {arr.dtype} to an Acronym file")


def _create(group: h5py.Group, name: str, value: Any) -> None:
    data, dtype = _h5_value(value)
    kwargs: dict[str, Any] = {}
    if isinstance(data, np.ndarray) and data.ndim >= 1 and data.size > 0:
        # Acronym's arrays are gzip (level 4) with h5py's automatic chunks; scalars contiguous.
        kwargs["compression"] = "gzip"
    # track_times=False: no timestamps in object headers, so identical input gives identical
    # bytes.
    group.create_dataset(name, data=data, dtype=dtype, track_times=False, **kwargs)


def _group(parent: h5py.Group, name: str) -> h5py.Group:
    """A sub-group without timestamps (h5py's ``create_group`` has no ``track_times``)."""
    gcpl = h5py.h5p.create(h5py.h5p.GROUP_CREATE)
    gcpl.set_obj_track_times(False)
    return h5py.Group(h5py.h5g.create(parent.id, name.encode("utf-8"), gcpl=gcpl))


def write_grasp_file(
    path: str | Path,
    transforms: np.ndarray,
    success: np.ndarray,
    mesh_file: str,
    scale: float,
    *,
    qualities: dict[str, np.ndarray] | None = None,
    object_info: dict[str, Any] | None = None,
    gripper: dict[str, Any] | None = None,
    judge: str = "flex",
    judge_parameters: dict[str, Any] | None = None,
) -> Path:
    """Write grasps in Acronym's HDF5 layout and dtypes; returns the path.

    ``transforms`` (G, 4, 4) are grasp poses in the object frame (metres, mesh frame after
    ``scale``), ``success`` (G,) bool becomes ``object_in_gripper`` i8; ``mesh_file`` is stored
    as ``object/file`` (relative to the folder holding ``meshes/``). ``qualities`` are more
    arrays under ``grasps/qualities/flex/``, ``object_info`` more datasets under ``object/``
    (com, inertia, mass, volume, density, friction), ``gripper`` overrides
    ``{"type": "panda", "configuration": [0.04]}``. Only what is given is written.
    ``judge`` names the labels' quality group: ``flex`` (the default) only for Acronym's own
    labels; acbins' judges (``oracle``, ``mujoco``) write ``grasps/qualities/<judge>/`` with
    the attributes ``judge`` and ``parameters`` (``judge_parameters`` as JSON), and name it
    in the file's ``success_quality`` attribute.

    The same input gives byte-identical files (no timestamps, keys written in sorted order).
    The file is written next to ``path`` and renamed into place, so a reader never sees half
    of one. Raises ``ValueError`` on input that :func:`read_grasp_file` would reject.
    """
    path = Path(path)
    if not isinstance(judge, str) or not judge or "/" in judge:
        raise ValueError(f"{path}: judge must be a quality group name, got {judge!r}")
    T = np.asarray(transforms)
    _check_transforms(path, TRANSFORMS_KEY, T, ValueError)
    G = T.shape[0]
    success = np.asarray(success)
    if success.shape != (G,):
        raise ValueError(f"{path}: success has shape {success.shape}, expected ({G},)")
    if success.dtype.kind not in "biuf" or ((success != 0) & (success != 1)).any():
        raise ValueError(f"{path}: success must be booleans (or 0/1)")
    labels = (success == 1).astype(np.int64)
    scale = float(scale)
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"{path}: scale must be a finite number > 0, got {scale!r}")
    if not isinstance(mesh_file, str) or not mesh_file.strip():
        raise ValueError(f"{path}: mesh_file must be a non-empty string, got {mesh_file!r}")

    extra = dict(qualities or {})
    if SUCCESS_NAME in extra:
        given = np.asarray(extra.pop(SUCCESS_NAME))
        if given.shape != (G,) or not np.array_equal(given == 1, labels == 1):
            raise ValueError(f"{path}: qualities['{SUCCESS_NAME}'] disagrees with success")
    for name, values in extra.items():
        if np.ndim(values) < 1 or np.shape(values)[0] != G:
            raise ValueError(
                f"{path}: qualities[{name!r}] has shape {np.shape(values)}, expected ({G}, ...)"
            )
    info = dict(object_info or {})
    clash = {"file", "scale"} & set(info)
    if clash:
        raise ValueError(f"{path}: object_info may not hold {sorted(clash)}: pass them directly")
    grip: dict[str, Any] = {
        "type": DEFAULT_GRIPPER_TYPE,
        "configuration": np.asarray(DEFAULT_GRIPPER_CONFIGURATION, dtype=np.float64),
    }
    grip.update(gripper or {})

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        fcpl = h5py.h5p.create(h5py.h5p.FILE_CREATE)
        fcpl.set_obj_track_times(False)  # the root group's header, too, without timestamps
        fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
        fapl.set_fclose_degree(h5py.h5f.CLOSE_STRONG)
        fid = h5py.h5f.create(os.fsencode(tmp), h5py.h5f.ACC_TRUNC, fcpl=fcpl, fapl=fapl)
        with h5py.File(fid) as f:
            grasps = _group(f, "grasps")
            _create(grasps, "transforms", T.astype(np.float64))
            flex = _group(_group(grasps, "qualities"), judge)
            for name in sorted({*extra, SUCCESS_NAME}):
                _create(flex, name, labels if name == SUCCESS_NAME else extra[name])
            if judge != "flex":  # who labelled them, with what (Acronym's files: no attributes)
                flex.attrs["judge"] = judge
                flex.attrs["parameters"] = json.dumps(judge_parameters or {}, sort_keys=True,
                                                      default=str)
                f.attrs[SUCCESS_QUALITY_ATTR] = judge
            g = _group(f, "gripper")
            for name in sorted(grip):
                _create(g, name, grip[name])
            o = _group(f, "object")
            for name in sorted({*info, "file", "scale"}):
                value = {"file": mesh_file, "scale": np.float64(scale)}.get(name)
                _create(o, name, info[name] if value is None else value)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


LEGACY_SYNTH_HEADER = b"# acbins synth"  # acbins.synth.build.OBJ_HEADER's line in its meshes


def legacy_synth_note(grasp_file: GraspFile) -> str | None:
    """A note for a file ``acbins synth`` wrote before labels were named for their judge: its
    labels sit under ``flex`` though they are acbins' (oracle or physics), recognised by a
    ``flex`` group holding nothing but ``object_in_gripper`` and a mesh in synth's OBJ
    format (its ``# acbins synth`` header); None for any other file."""
    if grasp_file.quality != "flex" or set(grasp_file.qualities) - {SUCCESS_NAME}:
        return None
    try:
        with open(grasp_file.mesh_path, "rb") as fh:
            if fh.read(len(LEGACY_SYNTH_HEADER)) != LEGACY_SYNTH_HEADER:
                return None
    except OSError:
        return None
    folder = default_root(grasp_file.path)
    return (f"{grasp_file.path}: written by an older acbins synth: its labels under "
            "grasps/qualities/flex are acbins' judge's (oracle, or physics with synth "
            "--judge physics), not FleX's. Rename them once with: python -m "
            f"acbins.synth.migrate {folder} --judge oracle  (or --judge physics)")


def source_quality(root: str | Path) -> str:
    """The quality whose labels the first grasp file of the folder ``root`` holds
    (:attr:`GraspFile.quality`: ``flex`` for Acronym's): what ``render`` takes by default.
    ``flex`` when that file cannot be read (its object then fails with the reason)."""
    from acbins.sources.folder import list_grasp_files

    first = list_grasp_files(root)[0]
    try:
        return read_grasp_file(first, root, allow_outside=True).quality
    except SourceError:
        return "flex"
