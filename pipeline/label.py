"""``acbins label``: label every camera-frame grasp of every view with its approach bin.

``labels/y{ny}p{np}`` (O*V, G, 2) uint8 ``[c_pitch, c_yaw]`` is computed from ``views/grasps``
exactly as :meth:`acbins.bins.BinSpec.label_poses` computes it from
``pose_from_7(views/grasps)`` (float32 where that provably gives the same bin, the float64
operations of BinSpec elsewhere: :func:`compute_labels`), one task per object writing that
object's whole shard and then its label done-record. Several resolutions live side by side.
Re-running a resolution labels only the done objects whose labels are not recorded done
(nothing, when all are: a no-op); ``overwrite`` deletes the resolution and labels again.

Engines: labelling is arithmetic on stored arrays, so it runs without a cluster by default: in
one thread per core of this process for small stores (a local cluster costs ~4 s of start,
imports and shutdown before the first label, measured here), in spawned worker processes, one
per core, each opening the store once, from ``PROCESS_MIN_OBJECTS`` objects on. Threads add
throughput since shards are read and written directly (:mod:`acbins.store.shards`: blosc and
numpy release the GIL; through zarr its Python-side work held it): on 100 objects, 2 threads
22-32 M labels/s against 20-21 in one, in two runs of benchmarks/bench_label.py (noisy: the
threads' compute slows down while they share the machine). ``scheduler`` (or a
``client``) runs the same task on a Dask cluster, and ``engine="cluster"`` forces a local one.

This module imports no renderer (the engine and render modules do, for ~1.2 s): labelling
starts, and its worker processes start, in ~0.5 s.
"""

from __future__ import annotations

import contextlib
import threading
import time
import uuid
from collections.abc import Generator, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import zarr
from zarr.core.buffer import default_buffer_prototype
from zarr.storage import LocalStore

from acbins.bins import DEFAULT_BINS, BinSpec
from acbins.errors import AcbinsError
from acbins.label_kernel import compute_labels
from acbins.pipeline import executors
from acbins.pipeline.engine import default_workers
from acbins.pipeline.summary import STAGE_LABEL, FailedObject, RunSummary
from acbins.progress import Progress
from acbins.store import (
    create_labels,
    done_indices,
    failures,
    load_attrs,
    store_lock,
    write_failure,
)
from acbins.store.errors import is_store_write_error, stopped
from acbins.store.label_writer import LabelWriter, delete_labels
from acbins.store.shards import ShardFile

Engine = Literal["auto", "threads", "processes", "cluster"]
ENGINES: tuple[str, ...] = ("auto", "threads", "processes", "cluster")
LABEL_SOURCE = "views/grasps"
# From this many objects to label (V=100, G=1000: ~5 s in one process here), "auto" spawns one
# worker process per core: their start (~1-1.5 s: interpreters, numpy, zarr) is then a small
# part of the run (1000 objects: 33 M labels/s on 2 processes). Below it, one thread per core.
PROCESS_MIN_OBJECTS = 1000
PROCESS_BATCH = 8  # objects per submitted process task: one result message per 8 objects


class LabelError(AcbinsError):
    """A labelling run that cannot start: a bad bin spec, or objects not rendered yet."""


@dataclass(frozen=True)
class LabelTask:
    """One object's labelling: the store path, the resolution and the object index."""

    store: str
    spec: BinSpec
    index: int


@dataclass(frozen=True)
class LabelResult:
    index: int
    ok: bool
    labels: int = 0
    error: str | None = None
    seconds: dict[str, float] = field(default_factory=dict)
    store_error: bool = False  # the store refused a write (disk full, read-only): stop the run


@dataclass
class LabelSummary(RunSummary):
    """The outcome of one ``run_label``. ``labelled`` objects were labelled in this run,
    ``skipped`` had labels already, ``not_rendered`` failed to render (no data to label).
    ``labels_per_s`` counts grasp labels (V * G per object) per second of the whole run,
    read + compute + write; ``timings`` has the workers' summed ``read``, ``compute`` and
    ``write`` seconds and the driver's ``setup`` and ``run`` seconds."""

    store: Path
    spec: str
    objects: int
    labelled: int = 0
    skipped: int = 0
    not_rendered: int = 0
    failed: list[FailedObject] = field(default_factory=list)
    labels: int = 0
    seconds: float = 0.0
    labels_per_s: float = 0.0
    engine: str = ""
    workers: int = 0
    timings: dict[str, float] = field(default_factory=dict)


# --- one object -------------------------------------------------------------------------------


class _ReadBuffers(threading.local):
    """Per-thread destination of the grasps read: a fresh 2.8 MB array per object cost ~0.4 ms
    of page faults."""

    def __init__(self) -> None:
        self.buf: np.ndarray | None = None

    def get(self, shape: tuple[int, ...]) -> np.ndarray:
        if self.buf is None or self.buf.shape != shape:
            self.buf = np.empty(shape, dtype=np.float32)
        return self.buf


class Labeller:
    """Labels whole objects of one store at one spec, with the arrays opened once (opening them
    and the store's attributes per object cost more than labelling it). ``ids``: the store's
    ``objects/id``, for the done-records (read per object when not given). Shared by the
    threads of a run; each worker process and Dask task makes its own."""

    def __init__(self, store: str | Path, spec: BinSpec, *, ids: list[str] | None = None) -> None:
        self.store = str(store)
        self.spec = spec
        self.writer = LabelWriter(store, spec, ids=ids)
        c = self.writer.attrs.counts
        self.n_views = c.views
        self.shape = (c.views, c.grasps, 7)
        # the shard file directly when its layout allows (acbins' own: 2-3x faster), else zarr
        self.shards = ShardFile.open(store, LABEL_SOURCE)
        if self.shards is not None and self.shards.shard_shape != self.shape:
            self.shards = None
        self.source = None
        if self.shards is None:
            self.source = zarr.open_array(
                LocalStore(store, read_only=True), path=LABEL_SOURCE, mode="r"
            )
        self._buffers = _ReadBuffers()

    def read(self, index: int) -> np.ndarray:
        """Object ``index``'s ``views/grasps`` (V, G, 7), into this thread's buffer (valid
        until its next read)."""
        out = self._buffers.get(self.shape)
        if self.shards is not None:
            return self.shards.read((index, 0, 0), out=out)
        rows = slice(index * self.n_views, (index + 1) * self.n_views)
        nd = default_buffer_prototype().nd_buffer.from_numpy_array(out)
        self.source.get_basic_selection(rows, out=nd)
        return out

    def __call__(self, index: int) -> LabelResult:
        """Read object ``index``'s camera-frame grasps, label them, write its labels shard and
        done-record. An error is recorded as the object's label failure and reported back."""
        seconds: dict[str, float] = {}
        t0 = time.perf_counter()
        try:
            g7 = self.read(index)
            t1 = time.perf_counter()
            labels = compute_labels(g7, self.spec)
            t2 = time.perf_counter()
            self.writer.write(index, labels)
            t3 = time.perf_counter()
            seconds = {"read": t1 - t0, "compute": t2 - t1, "write": t3 - t2}
        except Exception as exc:
            error = f"{type(exc).__name__}: {exc}"
            store_error = is_store_write_error(exc)
            try:
                write_failure(self.store, index, STAGE_LABEL, exc, bins=self.spec)
            except Exception as err:  # a full disk refuses the record too
                error += f" (and recording it failed: {type(err).__name__}: {err})"
                store_error = store_error or is_store_write_error(err)
            return LabelResult(index, False, 0, error, seconds, store_error)
        return LabelResult(index, True, int(labels.shape[0] * labels.shape[1]), None, seconds)


def label_task(task: LabelTask) -> LabelResult:
    """One object's labelling as a Dask task (it opens the store's arrays itself)."""
    try:
        labeller = Labeller(task.store, task.spec)
    except Exception as exc:
        write_failure(task.store, task.index, STAGE_LABEL, exc, bins=task.spec)
        return LabelResult(task.index, False, 0, f"{type(exc).__name__}: {exc}")
    return labeller(task.index)


# A worker process's labeller, made once by _init_process (ProcessPoolExecutor's initializer).
_process_labeller: Labeller | None = None


def _init_process(store: str, spec: BinSpec, ids: list[str]) -> None:
    global _process_labeller
    _process_labeller = Labeller(store, spec, ids=ids)


def _label_batch(tasks: list[LabelTask]) -> list[LabelResult]:
    assert _process_labeller is not None, "worker not initialised"
    return [_process_labeller(t.index) for t in tasks]


# --- the run ----------------------------------------------------------------------------------


def bin_spec(ny: int, np_: int) -> BinSpec:
    """The resolution of the Python API's ``run_label(store, ny, np_)``, or :class:`LabelError`
    saying what is wrong with it (BinSpec's own validation)."""
    try:
        return BinSpec(ny, np_)
    except ValueError as exc:
        raise LabelError(str(exc)) from None


# Recorded with ``labels/<spec>`` beside its LabelSpec fields (which already hold the
# resolution and the conventions): where the labels come from.
LABEL_ATTRS: dict[str, Any] = {"from": LABEL_SOURCE}


def run_label(
    store: str | Path,
    spec: BinSpec | int = DEFAULT_BINS,
    np_: int | None = None,
    *,
    overwrite: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    engine: Engine = "auto",
    progress: Progress | None = None,
) -> LabelSummary:
    """Label every done object of ``store`` at resolution ``spec`` (a :class:`BinSpec`; the
    Python API's ``run_label(store, ny, np_)`` with two ints means ``BinSpec(ny, np_)``).

    Raises :class:`LabelError` for bad ints (0 bins, more than 255 on an axis) or when
    objects are still missing (neither done nor failed: finish ``acbins render`` first),
    :class:`acbins.store.StoreError` for a path that is not an acbins store,
    :class:`acbins.store.StoreLocked` while another run writes it. Objects that failed to
    render are skipped (``not_rendered``).

    ``engine``: ``"threads"`` labels in this process with ``workers`` threads (default: the
    cores; 1 is ``"serial"``); ``"processes"`` in ``workers`` spawned processes (default: the
    cores); ``"cluster"`` on a local Dask cluster of ``workers`` processes, as does any
    ``scheduler`` or ``client``; ``"auto"`` (default) uses processes from
    ``PROCESS_MIN_OBJECTS`` objects to label on a machine with more than one core (or
    ``workers`` > 1), else ``workers`` threads (default one).
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    t_start = time.perf_counter()
    if not isinstance(spec, BinSpec):
        spec = bin_spec(spec, np_)  # type: ignore[arg-type]  # None: BinSpec refuses it
    path = Path(store).absolute()
    attrs = load_attrs(path)  # refuses what is not an acbins store
    n_objects = attrs.counts.objects
    summary = LabelSummary(store=path, spec=spec.name, objects=n_objects)
    with store_lock(path):
        done = set(done_indices(path))
        broken = set(failures(path)) - done
        missing = sorted(set(range(n_objects)) - done - broken)
        if missing:
            raise LabelError(
                f"{path}: {len(missing)} of {n_objects} objects are not rendered yet "
                f"(indices {_few(missing)}); run `acbins render` to finish them, then label"
            )
        summary.not_rendered = len(broken)
        if overwrite:
            delete_labels(path, spec)
        create_labels(path, spec, LABEL_ATTRS)
        labelled = set(done_indices(path, spec.name))
        todo = sorted(done - labelled)
        summary.skipped = len(done & labelled)
        tasks = [LabelTask(str(path), spec, i) for i in todo]
        summary.timings["setup"] = time.perf_counter() - t_start
        t = time.perf_counter()
        use_dask = client is not None or bool(scheduler) or engine == "cluster"
        if use_dask:
            runner = _dask_results(tasks, workers, scheduler, client, summary)
            summary.engine = "dask"
        else:
            n = default_workers() if workers is None else max(int(workers), 1)
            procs = engine == "processes" or (
                engine == "auto" and n > 1 and len(tasks) >= PROCESS_MIN_OBJECTS
            )
            ids = load_ids(path) if tasks else []
            if procs:
                runner = _process_results(tasks, n, ids)
                summary.engine = "processes"
            else:
                runner = _thread_results(tasks, n, ids)
                summary.engine = "serial" if n == 1 else "threads"
            summary.workers = n
        _collect(runner, tasks, summary, progress)
        summary.timings["run"] = time.perf_counter() - t
    summary.seconds = time.perf_counter() - t_start
    if summary.labels:
        summary.labels_per_s = summary.labels / max(summary.seconds, 1e-9)
    return summary


def _few(idx: list[int], k: int = 10) -> str:
    head = ", ".join(str(i) for i in idx[:k])
    return head + (f", ... ({len(idx) - k} more)" if len(idx) > k else "")


def _thread_results(
    tasks: list[LabelTask], n: int, ids: list[str]
) -> Iterator[tuple[LabelTask, LabelResult]]:
    if not tasks:
        return
    labeller = Labeller(tasks[0].store, tasks[0].spec, ids=ids)
    yield from executors.thread_results(lambda t: labeller(t.index), tasks, n, "acbins-label")


def _process_results(
    tasks: list[LabelTask], n: int, ids: list[str]
) -> Iterator[tuple[LabelTask, LabelResult]]:
    """Results from ``n`` spawned worker processes, each with one :class:`Labeller`, fed
    ``PROCESS_BATCH`` objects a task (:func:`acbins.pipeline.executors.process_results`)."""
    if not tasks:
        return
    store, spec = tasks[0].store, tasks[0].spec
    local: list[Labeller] = []

    def here(batch: list[LabelTask]) -> list[LabelResult]:
        if not local:
            local.append(Labeller(store, spec, ids=ids))
        return [local[0](t.index) for t in batch]

    yield from executors.process_results(
        _label_batch, tasks, n, PROCESS_BATCH, _init_process, (store, spec, ids), here
    )


def _dask_results(
    tasks: list[LabelTask],
    workers: int | None,
    scheduler: str | None,
    client: Any,
    summary: LabelSummary,
) -> Iterator[tuple[LabelTask, LabelResult]]:
    from acbins.pipeline import engine as eng

    token = uuid.uuid4().hex[:8]
    with eng.dask_client(workers, scheduler, client=client) as c:
        summary.workers = len(c.nthreads())
        keys = [f"acbins-label-{token}-{t.spec.name}-{t.index:06d}" for t in tasks]
        for task, res, exc in eng.run_tasks(c, label_task, tasks, keys):
            if res is None:
                msg = f"task did not finish: {type(exc).__name__}: {exc}"
                with contextlib.suppress(Exception):
                    write_failure(task.store, task.index, STAGE_LABEL, msg, bins=task.spec)
                res = LabelResult(task.index, False, 0, msg)
            yield task, res


def _collect(
    results: Generator[tuple[LabelTask, LabelResult], None, None],
    tasks: list[LabelTask],
    summary: LabelSummary,
    progress: Progress | None,
) -> None:
    t0 = time.perf_counter()
    for name in ("read", "compute", "write"):
        summary.timings[name] = 0.0
    failed: list[tuple[int, str]] = []
    with contextlib.closing(results):
        for n_done, (_task, res) in enumerate(results, 1):
            if res.store_error:
                # every later object would fail the same way: stop (closing the generator
                # cancels what has not started); a re-run resumes from the done-records
                results.close()
                what = f"labelling object {res.index}: {res.error}"
                raise stopped(summary.store, what, summary.labelled)
            if res.ok:
                summary.labelled += 1
                summary.labels += res.labels
            else:
                failed.append((res.index, res.error or ""))
            for name, sec in res.seconds.items():
                summary.timings[name] += sec
            if progress is not None:
                rate = summary.labels / max(time.perf_counter() - t0, 1e-9)
                progress(n_done, len(tasks), f"{rate / 1e6:.1f} M labels/s")
    if failed:
        ids = load_ids(summary.store)
        stage = STAGE_LABEL
        summary.failed = [FailedObject(i, ids[i], stage, err) for i, err in sorted(failed)]


def load_ids(store: Path) -> list[str]:
    """``objects/id`` of the store, in store order."""
    arr = zarr.open_array(LocalStore(store, read_only=True), path="objects/id", mode="r")
    return [str(x) for x in arr[:]]
