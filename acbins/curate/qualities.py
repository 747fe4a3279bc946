"""The judge-disagreement grasp filter of ``acbins select --judges A,B --disagree exclude|keep``.

A store holds one success label per grasp (``grasps/success``, from the quality named in
``settings.quality``); the other judges' labels live in the source's grasp files, as
``grasps/qualities/<name>/object_in_gripper`` (``flex``: Acronym's FleX labels; ``mujoco``:
what ``acbins relabel`` writes beside them). :func:`read_judge_labels` reads, for each object,
its grasp file from the store's source folder (:meth:`acbins.store.reader.Store.source_files`)
at the rows ``grasps/source_index`` names, and :func:`agreement_mask` marks the stored grasps
on which the judges agree. Before trusting a file it checks that the file still gives the
store's own labels (the store's quality at those rows equals ``grasps/success``): a source
changed since the render is refused, not silently mixed in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from acbins.curate.errors import CurateError
from acbins.errors import SourceError
from acbins.sources.acronym import read_grasp_file, read_quality
from acbins.store.errors import StoreError
from acbins.store.reader import Store
from acbins.store.table import read_column

DISAGREE = ("exclude", "keep")


@dataclass(frozen=True)
class JudgeTask:
    """Read quality ``judges`` of grasp file ``grasp_path`` (of source folder ``source``) at
    ``rows``; ``stored`` is the store's quality name and ``success`` its labels at those rows
    (the check that the file is still the one rendered)."""

    grasp_path: str
    source: str
    judges: tuple[str, ...]
    rows: tuple[int, ...]
    stored: str
    success: tuple[bool, ...]


def read_judges(task: JudgeTask) -> np.ndarray:
    """``(J, G)`` bool: each judge's success label of the stored grasps. Raises
    :class:`CurateError` naming the file when a quality is missing or malformed, or when the
    file no longer gives the store's labels. Runs in a worker: takes paths."""
    try:
        gf = read_grasp_file(task.grasp_path, root=task.source)
        rows = np.asarray(task.rows, dtype=np.int64)
        if rows.size and (rows.min() < 0 or rows.max() >= gf.n_grasps):
            raise CurateError(
                f"{task.grasp_path}: grasps/source_index names rows up to {int(rows.max())}, "
                f"the file holds {gf.n_grasps} grasps (the source changed since the render)"
            )
        stored = read_quality(gf, task.stored)[rows]
        if not np.array_equal(stored, np.asarray(task.success, dtype=bool)):
            raise CurateError(
                f"{task.grasp_path}: its {task.stored!r} labels at grasps/source_index differ "
                "from the store's grasps/success (the source changed since the render); "
                "nothing was written"
            )
        return np.stack([read_quality(gf, name)[rows] for name in task.judges])
    except SourceError as e:
        raise CurateError(f"{e}; nothing was written") from None


def parse_judges(text: str | Sequence[str]) -> tuple[str, ...]:
    """``"flex,mujoco"`` (or a list) as a tuple of two or more distinct quality names."""
    names = [n.strip() for n in (text.split(",") if isinstance(text, str) else text)]
    if len(names) < 2 or any(not n for n in names) or len(set(names)) != len(names):
        raise CurateError(
            f"--judges needs two or more distinct quality names (e.g. flex,mujoco), got {text!r}"
        )
    return tuple(names)


def read_judge_labels(
    store: Store, judges: Sequence[str], objects: np.ndarray, mapper
) -> dict[int, np.ndarray]:
    """Object index -> ``(J, G)`` bool labels of ``judges`` for the stored grasps of the done
    objects among ``objects`` ((O,) bool). Refuses (:class:`CurateError`) a store without a
    reachable source folder, without ``grasps/source_index``, or an object without its grasp
    file."""
    src = store.attrs.source
    if src is None:
        raise CurateError(
            f"{store.path}: the store records no single source folder (merged from several "
            "sources?), so its judges' labels cannot be read"
        )
    root = Path(src.path)
    if not root.is_dir():
        raise CurateError(
            f"{store.path}: its source folder {root} is not reachable (the judges' labels are "
            "read from its grasp files); nothing was written"
        )
    try:
        files = store.source_files()
    except SourceError as e:
        raise CurateError(f"{e}; nothing was written") from None
    O, G = store.n_objects, store.n_grasps  # noqa: E741
    try:
        source_index = read_column(store.path, "grasps/source_index").reshape(O, G)
    except StoreError:
        raise CurateError(
            f"{store.path}: no grasps/source_index (a format 1.0 store), so its grasps cannot "
            "be matched to the source file's rows"
        ) from None
    success = read_column(store.path, "grasps/success").reshape(O, G)
    wanted = np.flatnonzero(np.asarray(objects, dtype=bool) & store.done)
    tasks = []
    for i in wanted:
        oid = str(store.objects.id[i])
        if oid not in files:
            raise CurateError(f"{root}: no grasp file of object {oid} in {root / 'grasps'}")
        if (source_index[i] < 0).any():
            raise CurateError(
                f"{store.path}: object {oid} has no recorded grasps/source_index (-1)"
            )
        tasks.append(
            JudgeTask(
                str(files[oid]),
                str(root),
                tuple(judges),
                tuple(int(r) for r in source_index[i]),
                store.attrs.settings.quality,
                tuple(bool(x) for x in success[i]),
            )
        )
    return dict(zip((int(i) for i in wanted), mapper(read_judges, tasks), strict=True))


def agreement_mask(
    labels: dict[int, np.ndarray], n_objects: int, n_grasps: int, disagree: str
) -> np.ndarray:
    """``(O, G)`` bool: with ``disagree="exclude"`` the grasps on which every judge gives the
    same label, with ``"keep"`` those on which they do not (objects without labels: none)."""
    if disagree not in DISAGREE:
        raise CurateError(f"--disagree must be one of {DISAGREE}, got {disagree!r}")
    out = np.zeros((n_objects, n_grasps), dtype=bool)
    for i, lab in labels.items():
        agree = (lab == lab[:1]).all(axis=0)
        out[i] = agree if disagree == "exclude" else ~agree
    return out
