"""``acbins render`` end to end: plan -> render -> transform -> write, on the Dask engine.

The driver (this process) holds the store's writer lock for the whole run, plans the source
(on the workers), creates or reopens the store, and submits one task per object that has no
done-record yet. Each task loads its object's grasp file and mesh itself, renders, transforms,
writes its object's whole shard of every array and then the done-record; a failure inside a task
is recorded with its stage and error, and the other objects go on. Re-running the same command
resumes; the same seed gives identical arrays whatever the worker count, order, retries or
resumes (every random draw comes from the object's own seed).

Exit codes (:attr:`RenderSummary.exit_code`): 0 every object asked for is done, 3 some failed
(recorded in the store; a re-run retries them). The CLI adds 2 for a refused run (a store made
with other settings, a store in use, an unusable source) and for one stopped because the store
cannot be written (:class:`acbins.store.StoreWriteError`: a full or read-only disk).

A full or read-only disk is the store's failure, not the objects': the first task that cannot
write (``ENOSPC``, ``EROFS``, ``EACCES``, ...) stops the run, the objects not started are not
attempted (rendering them would be lost work), and what was done stays done (its done-records
were written), so the same command resumes once there is room.
"""

from __future__ import annotations

import contextlib
import logging
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from acbins.errors import AcbinsError
from acbins.outputs import refuse_overlap
from acbins.pipeline import engine
from acbins.pipeline.plan import empty_split_warning, plan_source
from acbins.pipeline.stages import object_data, render_object, transform_grasps
from acbins.pipeline.summary import (
    STAGE_PLAN,
    STAGE_RENDER,
    STAGE_TRANSFORM,
    STAGE_WRITE,
    FailedObject,
    RunSummary,
)
from acbins.progress import Progress
from acbins.render.backends import BACKENDS
from acbins.sources.acronym import (
    legacy_synth_note,
    load_mesh,
    read_grasp_file,
    read_quality,
    source_quality,
)
from acbins.sources.folder import list_grasp_files
from acbins.store import (
    RenderSettings,
    StoreError,
    StoreMismatch,
    create_store,
    done_indices,
    integrity,
    layout,
    load_attrs,
    records,
    store_lock,
    write_failure,
    write_object,
)
from acbins.store.errors import is_store_write_error, stopped
from acbins.store.swap import finish_interrupted
from acbins.store.writer import check_output_store

TIMED_STAGES = ("load", "render", "transform", "write")
# done-records, newest first, whose files a resume checks byte for byte (crc32c), beyond the
# size check every record gets: the writes a power cut can have lost are the last ones
VERIFY_NEWEST = 16

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RenderTask:
    """What one render task receives: the store path, the object's index, id, grasp file path
    and per-object seed, and the run's settings. No meshes, no arrays."""

    store: str
    index: int
    id: str
    grasp_path: str
    seed: int
    settings: RenderSettings
    allow_outside: bool = False  # a mesh outside the source folder may be read


@dataclass(frozen=True)
class TaskResult:
    """What a task reports back: success, or the stage and error it failed with; the seconds
    it spent per stage; the worker (``host:pid``) and its peak memory (MiB)."""

    index: int
    id: str
    ok: bool
    stage: str | None = None
    error: str | None = None
    views: int = 0
    seconds: dict[str, float] = field(default_factory=dict)
    worker: str = ""
    peak_rss_mb: float = 0.0
    store_error: bool = False  # the store refused a write: stop the run (is_store_write_error)


@dataclass
class RenderSummary(RunSummary):
    """The outcome of one ``run_render``: counts, failures, times (seconds) and throughput.

    ``done`` objects were computed in this run, ``skipped`` were done before it, ``pending``
    were left for a later run by ``limit``. ``views_per_s`` is views written per second of the
    compute phase (from the first task submitted to the last result: render, back-projection,
    sampling, transform and write, all workers together); ``timings`` holds the driver's phases
    (``cluster``, ``plan``, ``create``, ``compute``) and the workers' summed per-stage seconds
    (``load``, ``render``, ``transform``, ``write``). ``warnings`` name workers of an existing
    cluster whose environment works against the run (:func:`engine.check_workers`).
    ``redone``: objects whose done-record's files were broken (stage ``"resume"``, the problem
    as error), rendered again in this run."""

    store: Path
    objects: int
    done: int = 0
    skipped: int = 0
    pending: int = 0
    failed: list[FailedObject] = field(default_factory=list)
    views: int = 0
    seconds: float = 0.0
    views_per_s: float = 0.0
    workers: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    peak_rss_mb: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    redone: list[FailedObject] = field(default_factory=list)  # done, but broken: rendered again
    splits: dict[str, int] = field(default_factory=dict)  # objects per split, as planned


def check_settings(out: Path, settings: RenderSettings) -> None:
    """Refuse, before any cluster starts, a store at ``out`` made with other render settings
    (:class:`StoreMismatch` naming the first one); ``create_store`` later compares the rest
    (source, objects, conventions) once the source is planned."""
    if not (out / "zarr.json").is_file():
        return
    stored = load_attrs(out).settings.model_dump(mode="json")
    asked = settings.model_dump(mode="json")
    for name in RenderSettings.model_fields:
        if stored.get(name) != asked.get(name):
            raise StoreMismatch(out, f"settings.{name}", stored.get(name), asked.get(name))


def check_arrays(out: Path) -> None:
    """Refuse to resume a store one of whose arrays lost its ``zarr.json`` (every object's
    data in it would be unreadable, yet its done-records say done)."""
    names = [s.name for s in layout.object_arrays(0)] + list(layout.expected_shapes(1, 1, 1))
    missing = integrity.missing_arrays(out, names)
    if missing:
        raise StoreError(
            out,
            f"the store is damaged: {', '.join(m + '/zarr.json' for m in missing)} missing, so "
            "no object's data in it can be read; `acbins validate` lists the defects, "
            "--overwrite makes the store again",
        )


DISTANCE_SAMPLE = 3  # objects whose meshes the driver loads to judge --distance up front


class DistanceError(AcbinsError, ValueError):
    """The camera distance puts every camera inside the objects: the run is refused."""


def check_distance(plan: Any, settings: RenderSettings, allow_outside: bool = False) -> None:
    """Refuse (:class:`DistanceError`), before any object is rendered, a camera distance that
    puts every camera inside the bounding box of the objects: judged on up to
    :data:`DISTANCE_SAMPLE` objects spread over the plan (their meshes are loaded here), and
    refused only when it holds for all of them (sizes differ; the others are judged per
    object)."""
    ok = [o for o in plan.objects if o.ok]
    if not ok:
        return
    picks = sorted({0, len(ok) // 2, len(ok) - 1})[:DISTANCE_SAMPLE]
    hi = settings.distance[1]
    worst = None
    for k in picks:
        try:
            mesh = load_mesh(read_grasp_file(ok[k].grasp_path, allow_outside=allow_outside))
        except Exception:
            return
        need = float(mesh.extents.min()) / 2
        if hi >= need:
            return
        worst = (ok[k].id, mesh.extents, need)
    oid, extents, need = worst
    raise DistanceError(
        f"--distance {settings.distance[0]:g} {hi:g} puts every camera inside the objects' "
        f"bounding boxes (e.g. {oid}: extent {np.round(extents, 4).tolist()} m needs cameras "
        f"at least {need:.3g} m from its centre); choose a larger distance"
    )


def _legacy_note(grasp_file: Path) -> str | None:
    """The note of :func:`acbins.sources.acronym.legacy_synth_note` for the source's first
    file (a folder an older ``acbins synth`` wrote), or None."""
    try:
        return legacy_synth_note(read_grasp_file(grasp_file, allow_outside=True))
    except Exception:  # an unreadable file fails its object later, with the reason
        return None


def render_task(task: RenderTask) -> TaskResult:
    """Render, transform and write one object (runs on a worker). Any error is recorded in the
    store as the object's failure, with the stage it happened in, and reported back, also when
    recording it fails (then the report says so): retrying would fail the same way."""
    s = task.settings
    seconds: dict[str, float] = {}
    stage = STAGE_RENDER
    t = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal t
        now = time.perf_counter()
        seconds[name] = now - t
        t = now

    try:
        gf = read_grasp_file(task.grasp_path, allow_outside=task.allow_outside)
        labels = read_quality(gf, s.quality)  # which labels become grasps/success
        mesh = load_mesh(gf)
        lap("load")
        renderer = engine.worker_renderer(s.backend, s.width, s.height)
        views = render_object(mesh, s, task.seed, renderer)
        lap("render")
        stage = STAGE_TRANSFORM
        grasps = transform_grasps(gf.transforms, labels, views.camera_pose, s.grasps, task.seed)
        lap("transform")
        stage = STAGE_WRITE
        write_object(task.store, task.index, object_data(views, grasps))
        lap("write")
    except Exception as exc:
        error = _describe(exc)
        store_error = stage == STAGE_WRITE and is_store_write_error(exc)
        try:
            write_failure(task.store, task.index, stage, exc)
        except Exception as err:  # e.g. the disk is full: the record cannot be written either
            error += f" (and recording it failed: {_describe(err)})"
            store_error = store_error or is_store_write_error(err)
        return TaskResult(
            task.index, task.id, False, stage, error, 0, seconds,
            engine.worker_name(), engine.peak_rss_mb(), store_error,
        )
    return TaskResult(
        task.index, task.id, True, None, None, s.views, seconds,
        engine.worker_name(), engine.peak_rss_mb(),
    )


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def run_render(
    source: str | Path,
    out: str | Path,
    settings: RenderSettings | dict | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    limit: int | None = None,
    overwrite: bool = False,
    progress: Progress | None = None,
    allow_outside_source: bool = False,
) -> RenderSummary:
    """Render every object of the Acronym-style folder ``source`` into the store ``out``.

    ``settings`` (:class:`RenderSettings` or its fields; ``backend`` one of
    :data:`acbins.render.backends.BACKENDS`) fix the views, grasps, points, camera, seed and
    split. The engine is ``client`` (a ``distributed.Client`` the caller owns), else the cluster
    at ``scheduler``, else a local cluster of ``workers`` processes (default: core count).
    ``limit`` computes at most K of the objects still to do (in store order) and leaves the rest
    for a later run; ``overwrite`` replaces a store made with other settings (without it such a
    store raises :class:`acbins.store.StoreMismatch`, naming the setting). A second run on a
    store in use raises :class:`acbins.store.StoreLocked`; an unusable source folder
    :class:`acbins.errors.SourceError`; a store that cannot be written (full or read-only
    disk) :class:`acbins.store.StoreWriteError`, after stopping the run (the objects done so
    far stay done).
    Per-object failures do not raise: they are in the summary and the store.
    A grasp file whose ``object/file`` leaves the source folder (absolute, ``..``, a symlink
    out) fails its object unless ``allow_outside_source``. ``progress(done, total, rate)`` is
    called after each object computed in this run.
    """
    if not isinstance(settings, RenderSettings) and (settings or {}).get("quality") is None:
        # the labels the files name (flex for Acronym's, oracle/mujoco for synth's)
        settings = {**(settings or {}), "quality": source_quality(source)}
    settings = RenderSettings.model_validate(settings or {})
    if settings.backend not in BACKENDS:
        raise ValueError(
            f"unknown render backend {settings.backend!r}; choose one of {', '.join(BACKENDS)}"
        )
    if limit is not None and limit < 0:
        raise ValueError(f"limit must be >= 0, got {limit}")
    t_start = time.perf_counter()
    out = Path(out).absolute()
    refuse_overlap(out, [source], what="store")  # before anything is read, made or deleted
    files = list_grasp_files(source)  # an unusable source is refused before any cluster starts
    note = _legacy_note(files[0])
    finish_interrupted(out)  # an in-place split killed mid-swap: its store back, not a new one
    exists = check_output_store(out, overwrite=overwrite)  # a user's folder: refused now
    if exists and not overwrite:
        check_settings(out, settings)
        check_arrays(out)
    summary = RenderSummary(store=out, objects=0)
    if note is not None:
        summary.warnings.append(note)
        log.warning("acbins render: %s", note)
    timings = summary.timings
    token = uuid.uuid4().hex[:8]
    with store_lock(out):
        t = time.perf_counter()
        with engine.dask_client(workers, scheduler, backend=settings.backend, client=client) as c:
            timings["cluster"] = time.perf_counter() - t
            summary.workers = len(c.nthreads())
            if client is not None or scheduler:  # workers this run did not start
                for worker, problems in engine.check_workers(c, settings.backend).items():
                    for problem in problems:
                        summary.warnings.append(f"worker {worker}: {problem}")

            t = time.perf_counter()
            plan = plan_source(
                source, settings.seed, settings.split_test,
                mapper=engine.client_mapper(c, f"acbins-plan-{token}"),
                allow_outside=allow_outside_source,
            )
            timings["plan"] = time.perf_counter() - t
            check_distance(plan, settings, allow_outside_source)  # refused now, not per object
            splits = [o.split for o in plan.objects]
            summary.splits = {sp: splits.count(sp) for sp in layout.SPLITS}
            empty = empty_split_warning(splits, settings.split_test)
            if empty:
                summary.warnings.append(empty)  # the CLI prints the summary's warnings

            t = time.perf_counter()
            create_store(
                out, settings=settings, objects=plan.entries(), source=plan.source_info(),
                overwrite=overwrite,
            )
            timings["create"] = time.perf_counter() - t
            summary.objects = len(plan)

            done = set(done_indices(out))
            # a done-record is trusted only while its files are what it lists: those that are
            # not (deleted, truncated, or for the newest records changed) are rendered again
            ids = {o.index: o.id for o in plan.objects}
            for i, why in sorted(integrity.verify_done(out, done, newest=VERIFY_NEWEST).items()):
                records.remove(out, layout.record_key(layout.DONE, i))
                done.discard(i)
                summary.redone.append(FailedObject(i, ids.get(i, ""), "resume", why))
                log.warning("acbins render: object %d is done but broken (%s): redoing it", i, why)
            summary.skipped = len(done)
            for o in plan.failed:
                try:
                    write_failure(out, o.index, STAGE_PLAN, o.error or "unreadable")
                except OSError as exc:
                    if is_store_write_error(exc):
                        what = f"recording object {o.index} ({o.id}): {_describe(exc)}"
                        raise stopped(out, what, 0) from exc
                    raise
                summary.failed.append(FailedObject(o.index, o.id, STAGE_PLAN, o.error or ""))
            todo = [o for o in plan.objects if o.ok and o.index not in done]
            if limit is not None:
                summary.pending = max(len(todo) - limit, 0)
                todo = todo[:limit]
            tasks = [
                RenderTask(
                    str(out), o.index, o.id, o.grasp_path, o.seed, settings, allow_outside_source
                )
                for o in todo
            ]
            keys = [f"acbins-render-{token}-{tk.index:06d}" for tk in tasks]
            _compute(c, tasks, keys, summary, progress)
    summary.seconds = time.perf_counter() - t_start
    return summary


def _compute(
    client: Any,
    tasks: list[RenderTask],
    keys: list[str],
    summary: RenderSummary,
    progress: Progress | None,
) -> None:
    timings = summary.timings
    for name in TIMED_STAGES:
        timings[name] = 0.0
    t0 = time.perf_counter()
    halted: TaskResult | None = None
    results = engine.run_tasks(client, render_task, tasks, keys)
    # closing: on a stop the tasks not finished are cancelled now, not when garbage collected
    with contextlib.closing(results):
        for n_done, (task, res, exc) in enumerate(results, 1):
            if res is None:
                res = _lost(task, exc)
            if res.store_error:
                halted = res
                break
            if res.ok:
                summary.done += 1
                summary.views += res.views
            else:
                summary.failed.append(
                    FailedObject(res.index, res.id, res.stage or "", res.error or "")
                )
            for name, sec in res.seconds.items():
                timings[name] = timings.get(name, 0.0) + sec
            if res.worker:
                summary.peak_rss_mb[res.worker] = max(
                    summary.peak_rss_mb.get(res.worker, 0.0), res.peak_rss_mb
                )
            if progress is not None:
                elapsed = max(time.perf_counter() - t0, 1e-9)
                progress(n_done, len(tasks), f"{summary.views / elapsed:.0f} views/s")
    timings["compute"] = time.perf_counter() - t0
    if summary.views:
        summary.views_per_s = summary.views / max(timings["compute"], 1e-9)
    if halted is not None:
        what = f"writing object {halted.index} ({halted.id}): {halted.error}"
        raise stopped(summary.store, what, summary.done)


def _lost(task: RenderTask, exc: BaseException | None) -> TaskResult:
    """A task whose error escaped it (its worker died, or recording its failure failed):
    record the failure from the driver where the store still takes it."""
    msg = f"task did not finish: {type(exc).__name__}: {exc}"
    store_error = False
    try:
        write_failure(task.store, task.index, STAGE_RENDER, msg)
    except Exception as err:  # the store itself is broken: the summary still says what happened
        msg += f" (and recording it failed: {_describe(err)})"
        store_error = is_store_write_error(err)
    return TaskResult(task.index, task.id, False, STAGE_RENDER, msg, store_error=store_error)
