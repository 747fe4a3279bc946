"""``acbins relabel SOURCE --out DIR``: new labels for an Acronym-style folder, beside FleX's.

The output is an Acronym-style folder of its own: ``DIR/grasps/<file>.h5`` is a byte copy of the
source's grasp file with one group added, ``grasps/qualities/<quality>/`` (``object_in_gripper``
int8 0/1, the judge's motion measures as float64 for the physics judge, and ``reason`` uint8:
why a grasp was not simulated, 0 where it was; see :class:`acbins.sim.protocol.SimReason`).
FleX's ``grasps/qualities/flex`` and everything else in the file are never rewritten. The mesh
each file names is linked into ``DIR/meshes/...`` (a hard link where source and output share a
file system, else a symbolic link), never copied. The source folder is only read.

The run is staged like ``render``: one Dask task per object (:mod:`acbins.pipeline.engine`),
given paths only. Each task writes its grasp file (to a temporary name, renamed into place),
then its done-record ``DIR/.acbins-relabel/done/<id>.json``; resume trusts the done-records.
A task that fails records ``DIR/.acbins-relabel/failed/<id>.json`` with the stage and error,
and the others go on. The settings (judge, quality name, physics parameters) are recorded in
``DIR/.acbins-relabel/settings.json``; a run with other settings against the same ``DIR`` is
refused, and so is a ``DIR`` that is neither new (missing or empty) nor a relabel output of the
same ``SOURCE`` (:func:`claim_output`): relabel never writes into a user's folder. One run at a
time writes a ``DIR``: it holds ``DIR.lock`` beside it (:class:`acbins.store.lock.StoreLock`, the
store's lock). The physics judge is deterministic and uses no random draws, so the output does not
depend on the worker count, order, retries or resumes.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from acbins import __version__
from acbins.errors import UsageError
from acbins.grasps.judges import JUDGE_NAMES, QUALITY, JudgeName
from acbins.outputs import foreign_entries, is_empty_dir, resolved
from acbins.pipeline import engine
from acbins.pipeline.state import write_json
from acbins.pipeline.summary import RunSummary
from acbins.sources.folder import list_grasp_files, object_id
from acbins.store.lock import StoreLock

STATE_DIR = ".acbins-relabel"
STAGE_READ, STAGE_JUDGE, STAGE_WRITE = "read", "judge", "write"


class RelabelRefused(UsageError):
    """The run was refused (bad folders, or ``DIR`` made with other settings)."""


@dataclass(frozen=True)
class RelabelSettings:
    """What a relabel run is made with; recorded and compared on resume."""

    judge: str = "physics"
    quality: str = "mujoco"
    max_grasps: int | None = None  # judge only each file's first K grasps (the rest: reason 5)
    physics: dict[str, Any] = field(default_factory=dict)  # scene + shake parameters

    @staticmethod
    def for_judge(judge: str, max_grasps: int | None = None) -> RelabelSettings:
        if judge not in JUDGE_NAMES:
            raise RelabelRefused(f"--judge must be one of {sorted(JUDGE_NAMES)}, got {judge!r}")
        judge = str(JudgeName(judge).value)
        physics: dict[str, Any] = {}
        if judge == "physics":
            from acbins.sim.decompose import DEFAULT_MAX_PIECES, DEFAULT_THRESHOLD
            from acbins.sim.model import SceneParams
            from acbins.sim.protocol import ShakeParams

            physics = {
                "scene": asdict(SceneParams()),
                "shake": asdict(ShakeParams()),
                "coacd": {"threshold": DEFAULT_THRESHOLD, "max_pieces": DEFAULT_MAX_PIECES},
            }
        return RelabelSettings(judge, QUALITY[judge], max_grasps, physics)


@dataclass(frozen=True)
class RelabelTask:
    source: str
    out: str
    id: str
    grasp_path: str
    settings: RelabelSettings
    cache_dir: str | None = None


@dataclass(frozen=True)
class RelabelResult:
    id: str
    ok: bool
    stage: str | None = None
    error: str | None = None
    grasps: int = 0
    successes: int = 0
    seconds: float = 0.0
    worker: str = ""


@dataclass
class RelabelSummary(RunSummary):
    """Counts of one run: ``done`` in this run, ``skipped`` done before, ``failed`` (id,
    stage, error), grasps judged and the seconds the tasks spent."""

    store: Path
    objects: int
    done: int = 0
    skipped: int = 0
    pending: int = 0
    failed: list[dict[str, str]] = field(default_factory=list)
    grasps: int = 0
    successes: int = 0
    task_seconds: float = 0.0
    seconds: float = 0.0


def _state(out: Path) -> Path:
    return out / STATE_DIR


def _link(src: Path, dst: Path) -> None:
    """``dst`` -> ``src``: a hard link where possible, else a symbolic link (absolute)."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    if dst.is_symlink() or dst.exists():
        if dst.resolve() == src.resolve() or (dst.exists() and os.path.samefile(dst, src)):
            return
        dst.unlink()
    try:
        os.link(src, dst)
    except OSError:  # another file system, or links not allowed: a symbolic link instead
        os.symlink(src.resolve(), dst)


def _judge(mesh, source, transforms: np.ndarray, settings: RelabelSettings, cache_dir):
    """``(qualities dict of (G_judged,) arrays, error or None)``: the oracle with the file's
    friction, the physics judge with its density and friction."""
    from acbins.grasps.judges import make_judge

    judge = make_judge(settings.judge, mesh, object_info=source.object_info, cache_dir=cache_dir)
    r = judge.judge(transforms)
    q = dict(r.qualities)
    q["reason"] = r.reason.astype(np.uint8)
    return q, r.error


NOT_JUDGED = 5  # reason of grasps beyond --max-grasps (acbins.sim.protocol.SimReason.NOT_JUDGED)


def relabel_object(task: RelabelTask) -> RelabelResult:
    """One object: read its grasp file and mesh, judge its grasps, write the output file and
    link the mesh, then the done-record. Never raises: a failure is returned (and recorded)."""
    from acbins.sources.acronym import load_mesh, read_grasp_file

    t0 = time.perf_counter()
    out = Path(task.out)
    stage = STAGE_READ
    try:
        source = read_grasp_file(task.grasp_path, root=task.source)
        mesh = load_mesh(source)
        stage = STAGE_JUDGE
        G = source.n_grasps
        k = G if task.settings.max_grasps is None else min(G, task.settings.max_grasps)
        q, error = _judge(mesh, source, source.transforms[:k], task.settings, task.cache_dir)
        if error:
            raise ValueError(f"{source.mesh_path}: {error}")
        if k < G:  # grasps not judged: failures with their own reason, never successes
            q = {name: np.concatenate([v, np.full(G - k, NOT_JUDGED if name == "reason" else (
                0 if v.dtype.kind in "iu" else np.nan), v.dtype)]) for name, v in q.items()}
        stage = STAGE_WRITE
        dst = out / "grasps" / Path(task.grasp_path).name
        _write_grasp_file(Path(task.grasp_path), dst, task.settings.quality, q)
        _link(source.mesh_path, out / source.mesh_file)
        successes = int(np.count_nonzero(q["object_in_gripper"]))
        write_json(_state(out) / "done" / f"{task.id}.json", {
            "id": task.id, "file": dst.name, "grasps": G, "judged": k, "successes": successes,
            "quality": task.settings.quality,
        })
        failed = _state(out) / "failed" / f"{task.id}.json"
        failed.unlink(missing_ok=True)
        return RelabelResult(task.id, True, grasps=G, successes=successes,
                             seconds=time.perf_counter() - t0, worker=engine.worker_name())
    except Exception as exc:  # one object's failure never stops the others
        err = f"{type(exc).__name__}: {exc}"
        try:
            write_json(_state(out) / "failed" / f"{task.id}.json",
                        {"id": task.id, "stage": stage, "error": err})
        except OSError:
            pass
        return RelabelResult(task.id, False, stage, err, seconds=time.perf_counter() - t0,
                             worker=engine.worker_name())


def _write_grasp_file(src: Path, dst: Path, quality: str, q: dict[str, np.ndarray]) -> None:
    """Copy ``src`` to ``dst`` and add ``grasps/qualities/<quality>/`` (replacing that group in
    the copy if the source already had one); written beside ``dst`` and renamed into place."""
    import h5py

    if quality == "flex":
        raise ValueError("the quality name 'flex' is Acronym's and is never rewritten")
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.{os.getpid()}.tmp")
    shutil.copyfile(src, tmp)
    try:
        with h5py.File(tmp, "r+") as f:
            group_name = f"grasps/qualities/{quality}"
            if group_name in f:
                del f[group_name]
            g = f.require_group("grasps/qualities").create_group(group_name.split("/")[-1],
                                                                 track_order=True)
            for name in sorted(q):
                v = np.asarray(q[name])
                if name == "object_in_gripper":
                    v = v.astype(np.int8)
                elif name != "reason":
                    v = v.astype(np.float64)
                g.create_dataset(name, data=v, compression="gzip", track_times=False)
        os.replace(tmp, dst)
    finally:
        tmp.unlink(missing_ok=True)


def _check_folders(source: Path, out: Path) -> None:
    if not (source / "grasps").is_dir():
        raise RelabelRefused(f"{source}: not an Acronym-style folder (no grasps/ inside)")
    s, o = source.resolve(), out.resolve()
    if o == s or s in o.parents or o in s.parents:
        raise RelabelRefused(f"--out {out} must be outside the source folder {source} "
                             "(the source is never modified)")


SETTINGS = "settings.json"


def _recorded(out: Path) -> dict | None:
    """The recorded ``settings.json`` of a relabel output, or None where there is none."""
    path = _state(out) / SETTINGS
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise RelabelRefused(f"{path}: unreadable ({exc}); not resuming. Use another --out") \
            from None


def is_relabel_output(path: str | Path) -> bool:
    """Whether ``path`` is a folder a relabel run wrote (its ``.acbins-relabel/settings.json``)."""
    return (_state(Path(path)) / SETTINGS).is_file()


def claim_output(source: Path, out: Path, overwrite: bool) -> None:
    """Refuse ``out`` unless it is new (missing or empty, or holding only the state folder of a
    run killed before it recorded its settings) or a relabel output of this ``source``: a
    resume, or with ``overwrite`` a fresh start that first removes only what relabel wrote
    there (:func:`_remove_own`). ``overwrite`` never makes a user's folder writable."""
    if not out.exists() and not out.is_symlink():
        return
    if not out.is_dir():
        raise RelabelRefused(f"--out {out} exists and is not a folder; refusing to write there")
    if is_empty_dir(out):
        return
    theirs = _recorded(out)
    if theirs is None:
        if not foreign_entries(out, [STATE_DIR]):
            return  # a run killed before it recorded its settings: nothing of the user's here
        raise RelabelRefused(
            f"--out {out} is a folder that is not a relabel output (no {STATE_DIR}/{SETTINGS}); "
            "relabel writes only into a new or empty folder, or resumes its own output, with or "
            "without --overwrite: its files are not acbins'. Choose a new folder")
    src = theirs.get("source")
    if src is None:  # written before outputs recorded their source: its objects must be ours
        others = sorted(done_ids(out) - {object_id(p) for p in list_grasp_files(source)})
        if others:
            raise RelabelRefused(f"--out {out} holds relabelled objects that {source} does not "
                                 f"have ({', '.join(others[:3])}...): it is the relabel output "
                                 "of another source. Choose a new folder")
    elif resolved(src) != resolved(source):
        if not overwrite:
            raise RelabelRefused(f"--out {out} is the relabel output of {src}, not of {source}; "
                                 "choose a new folder (or --overwrite to replace that output)")
    if overwrite:
        _remove_own(out)


def _remove_own(out: Path) -> None:
    """Delete what relabel wrote in ``out``: the grasp files its records name, then its state
    folder. Linked meshes stay (they are links; a new run links its own again)."""
    state = _state(out)
    for sub in ("done", "failed"):
        for rec in sorted((state / sub).glob("*.json")) if (state / sub).is_dir() else []:
            try:
                name = json.loads(rec.read_text()).get("file") or f"{rec.stem}.h5"
            except (OSError, ValueError):
                name = f"{rec.stem}.h5"
            if sub == "done" and "/" not in name:
                (out / "grasps" / name).unlink(missing_ok=True)
    shutil.rmtree(state)


def _settings_check(out: Path, settings: RelabelSettings, overwrite: bool,
                    source: Path | None = None) -> None:
    """Compare ``settings`` with those ``out`` was made with (refused where they differ, unless
    ``overwrite``), or record them (with the resolved ``source``) for a new output."""
    path = _state(out) / SETTINGS
    # through JSON, as the recorded copy went: tuples become lists
    mine = {"settings": json.loads(json.dumps(asdict(settings)))}
    if path.exists() and not overwrite:
        theirs = _recorded(out) or {}
        a, b = theirs.get("settings", {}), mine["settings"]
        diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        if diff:
            raise RelabelRefused(f"{out} was relabelled with other settings ({', '.join(diff)}); "
                                 "use another --out or --overwrite")
        if source is not None and "source" not in theirs:
            write_json(path, {**theirs, "source": str(resolved(source))})
        return
    if overwrite and _state(out).exists():
        shutil.rmtree(_state(out))
    record = {**mine, "code_version": __version__}
    if source is not None:
        record["source"] = str(resolved(source))
    write_json(path, record)


def done_ids(out: Path) -> set[str]:
    """Objects with a done-record in ``out``."""
    folder = _state(Path(out)) / "done"
    return {p.stem for p in folder.glob("*.json")} if folder.is_dir() else set()


def run_relabel(
    source: str | Path,
    out: str | Path,
    *,
    judge: str = "physics",
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    limit: int | None = None,
    max_grasps: int | None = None,
    cache_dir: str | Path | None = None,
    overwrite: bool = False,
    on_result=None,
) -> RelabelSummary:
    """Relabel every object of ``source`` into ``out`` (see the module docstring). Raises
    :class:`RelabelRefused` for a refused run. ``on_result(result)`` is called per object."""
    t0 = time.perf_counter()
    source, out = Path(source), Path(out)
    _check_folders(source, out)
    settings = RelabelSettings.for_judge(judge, max_grasps)
    files = list_grasp_files(source)
    with StoreLock(out, what="relabel output", recover=False):  # one run per output
        claim_output(source, out, overwrite)
        out.mkdir(parents=True, exist_ok=True)
        _settings_check(out, settings, overwrite, source)
        return _run_locked(source, out, settings, files, t0, workers=workers,
                           scheduler=scheduler, client=client, limit=limit,
                           cache_dir=cache_dir, on_result=on_result)


def _run_locked(source: Path, out: Path, settings: RelabelSettings, files: list[Path],
                t0: float, *, workers, scheduler, client, limit, cache_dir,
                on_result) -> RelabelSummary:
    """The run itself, once ``out`` is claimed and locked."""
    done = done_ids(out)
    todo = [p for p in files if object_id(p) not in done]
    pending = 0
    if limit is not None:
        pending = max(0, len(todo) - limit)
        todo = todo[:limit]
    summary = RelabelSummary(store=out, objects=len(files), skipped=len(files) - len(todo)
                             - pending, pending=pending)
    tasks = [RelabelTask(str(source), str(out), object_id(p), str(p), settings,
                         None if cache_dir is None else str(cache_dir)) for p in todo]
    if tasks:
        with engine.dask_client(workers, scheduler, client=client) as c:
            keys = [f"relabel-{t.id}" for t in tasks]
            for _task, res, exc in engine.run_tasks(c, relabel_object, tasks, keys):
                if res is None:
                    res = RelabelResult(_task.id, False, STAGE_JUDGE,
                                        f"{type(exc).__name__}: {exc}")
                    write_json(_state(out) / "failed" / f"{_task.id}.json",
                                {"id": _task.id, "stage": res.stage, "error": res.error})
                if res.ok:
                    summary.done += 1
                    summary.grasps += res.grasps
                    summary.successes += res.successes
                else:
                    summary.failed.append({"id": res.id, "stage": res.stage or "",
                                           "error": res.error or ""})
                summary.task_seconds += res.seconds
                if on_result is not None:
                    on_result(res)
    summary.failed.sort(key=lambda f: f["id"])
    summary.seconds = time.perf_counter() - t0
    return summary
