"""``acbins label``: label every camera-frame grasp of every view with its approach bin.

``labels/y{ny}p{np}`` (O*V, G, 2) uint8 ``[c_pitch, c_yaw]`` is computed from ``views/grasps``
exactly as :meth:`acbins.bins.BinSpec.label_poses` computes it from
``pose_from_7(views/grasps)`` (the same float64 operations, only the third rotation column is
formed), one task per object writing that object's whole shard and then its label done-record.
Several resolutions live side by side. Re-running a resolution labels only the done objects
whose labels are not recorded done (nothing, when all are: a no-op); ``overwrite`` deletes the
resolution and labels again.

Engines: labelling is arithmetic on stored arrays, so by default it runs in this process
(threads, one per core: numpy and Blosc release the GIL) rather than paying a local cluster's
~4 s of start, imports and shutdown (measured here) before the first label; ``scheduler`` (or a
``client``) runs the same task on a Dask cluster, and ``engine="cluster"`` forces a local one.
"""

from __future__ import annotations

import contextlib
import math
import shutil
import time
import uuid
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import zarr
from zarr.storage import LocalStore

from acbins import conventions
from acbins.bins import MAX_BINS_PER_AXIS, BinSpec
from acbins.errors import AcbinsError
from acbins.pipeline import engine as eng
from acbins.pipeline.render import EXIT_FAILED, EXIT_OK, FailedObject
from acbins.pipeline.stages import STAGE_LABEL
from acbins.store import (
    create_labels,
    done_indices,
    failures,
    layout,
    load_attrs,
    store_lock,
    write_failure,
    write_labels,
)

Engine = Literal["auto", "threads", "cluster"]
ENGINES: tuple[str, ...] = ("auto", "threads", "cluster")
LABEL_SOURCE = "views/grasps"


class LabelError(AcbinsError):
    """A labelling run that cannot start: a bad bin spec, or objects not rendered yet."""


@dataclass(frozen=True)
class LabelTask:
    """One object's labelling: the store path, the spec name (``y8p4``) and the object
    index."""

    store: str
    spec: str
    index: int


@dataclass(frozen=True)
class LabelResult:
    index: int
    ok: bool
    labels: int = 0
    error: str | None = None
    seconds: dict[str, float] = field(default_factory=dict)


@dataclass
class LabelSummary:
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

    @property
    def exit_code(self) -> int:
        return EXIT_FAILED if self.failed else EXIT_OK

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["store"] = str(self.store)
        d["exit_code"] = self.exit_code
        return d


# --- the arithmetic ---------------------------------------------------------------------------


_TWO_PI = 2.0 * math.pi
_BELOW_TWO_PI = float(np.nextafter(_TWO_PI, 0.0))


def approach_from_7(grasps7: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Approach vector components ``(ax, ay, az)``, each ``(M,)`` float64 over the flattened
    leading axes of poses ``(..., 7)`` (translation, quaternion w, x, y, z): bit for bit
    ``pose_from_7(...)[..., :3, 2]``, i.e. the quaternion normalised and the third rotation
    column formed with the operations of :func:`acbins.se3.matrix_from_quat`, in their order.
    Raises ``ValueError`` for a zero or non-finite quaternion."""
    g = np.asarray(grasps7).reshape(-1, 7)
    # One contiguous float64 array per component: numpy is several times faster on these than
    # on the (M, 3) strided rows that BinSpec works on, and the arithmetic is the same.
    w, x, y, z = (g[:, k].astype(np.float64) for k in (3, 4, 5, 6))
    n = np.sqrt(((w * w + x * x) + y * y) + z * z)  # linalg.norm's sequential sum
    if not (np.isfinite(n).all() and (n > 0).all()):
        raise ValueError("camera-frame grasps hold zero or non-finite quaternions")
    w /= n
    x /= n
    y /= n
    z /= n
    return 2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)


def compute_labels(grasps7: np.ndarray, spec: BinSpec) -> np.ndarray:
    """``[c_pitch, c_yaw]`` uint8 ``(..., 2)`` of camera-frame grasps ``(..., 7)``: exactly
    ``spec.label_poses(pose_from_7(grasps7))``, computed on one array per component (the
    same float64 operations as :meth:`acbins.bins.BinSpec.angles` and ``label_angles``, in
    the same order; ``mod 2pi`` of atan2's (-pi, pi] written as its exact equivalent, a
    conditional ``+ 2pi``)."""
    g = np.asarray(grasps7)
    if g.ndim < 1 or g.shape[-1] != 7:
        raise ValueError(f"grasps must have shape (..., 7), got {g.shape}")
    ax, ay, az = approach_from_7(g)
    # BinSpec._unit: scale by the largest component, then normalise; only z is needed
    m = np.maximum(np.maximum(np.abs(ax), np.abs(ay)), np.abs(az))
    bx, by, bz = ax / m, ay / m, az / m
    uz = bz / np.sqrt((bx * bx + by * by) + bz * bz)
    pitch = np.arccos(np.clip(uz, -1.0, 1.0))
    t = np.arctan2(ay + 0.0, ax + 0.0)  # + 0.0: signed zeros read as +0, as in BinSpec
    yaw = np.where(t < 0, t + _TWO_PI, t)  # == np.mod(t, 2pi) for t in (-pi, pi]
    yaw = np.where(yaw >= _TWO_PI, _BELOW_TWO_PI, yaw)
    out = np.empty((pitch.size, 2), dtype=np.uint8)
    out[:, 0] = np.minimum(np.floor(spec.np * pitch / math.pi), spec.np - 1)
    out[:, 1] = np.minimum(np.floor(spec.ny * yaw / _TWO_PI), spec.ny - 1)
    return out.reshape((*g.shape[:-1], 2))


# --- one object -------------------------------------------------------------------------------


def label_task(task: LabelTask) -> LabelResult:
    """Read object ``task.index``'s camera-frame grasps, label them, write its labels shard and
    done-record. An error is recorded as the object's label failure and reported back."""
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    try:
        spec = BinSpec.parse(task.spec)
        n_views = load_attrs(task.store).counts.views
        arr = zarr.open_array(LocalStore(task.store, read_only=True), path=LABEL_SOURCE, mode="r")
        g7 = arr[task.index * n_views : (task.index + 1) * n_views]
        t1 = time.perf_counter()
        labels = compute_labels(g7, spec)
        t2 = time.perf_counter()
        write_labels(task.store, task.spec, task.index, labels)
        t3 = time.perf_counter()
        seconds = {"read": t1 - t0, "compute": t2 - t1, "write": t3 - t2}
    except Exception as exc:
        write_failure(task.store, task.index, STAGE_LABEL, exc, spec_name=task.spec)
        return LabelResult(task.index, False, 0, f"{type(exc).__name__}: {exc}", seconds)
    return LabelResult(task.index, True, int(labels.shape[0] * labels.shape[1]), None, seconds)


# --- the run ----------------------------------------------------------------------------------


def bin_spec(ny: int, np_: int) -> BinSpec:
    """The resolution, or :class:`LabelError` saying what is wrong with it."""
    for axis, n in (("yaw (--ny)", ny), ("pitch (--np)", np_)):
        if isinstance(n, bool) or not isinstance(n, int | np.integer):
            raise LabelError(f"{axis} bins must be an integer, got {n!r}")
        if not 1 <= n <= MAX_BINS_PER_AXIS:
            raise LabelError(
                f"{axis} bins must be in [1, {MAX_BINS_PER_AXIS}] (labels are uint8), got {n}"
            )
    return BinSpec(int(ny), int(np_))


def label_attrs(spec: BinSpec) -> dict[str, Any]:
    """Attributes recorded with ``labels/<spec>``, next to its :class:`LabelSpec` fields."""
    return {"bins": spec.as_dict(), "conventions": conventions.record(), "from": LABEL_SOURCE}


def delete_labels(store: str | Path, spec_name: str) -> None:
    """Remove ``labels/<spec_name>`` and its done and failure records (for ``overwrite``)."""
    root = Path(store).absolute()
    for rel in (
        f"labels/{spec_name}",
        layout.record_dir(layout.DONE, spec_name),
        layout.record_dir(layout.FAILURES, spec_name),
    ):
        shutil.rmtree(root / rel, ignore_errors=True)


def run_label(
    store: str | Path,
    ny: int = 8,
    np_: int = 4,
    *,
    overwrite: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    engine: Engine = "auto",
    progress: bool = False,
) -> LabelSummary:
    """Label every done object of ``store`` at ``ny`` yaw x ``np_`` pitch bins.

    Raises :class:`LabelError` for a bad spec (0 bins, more than 255 on an axis) or when
    objects are still missing (neither done nor failed: finish ``acbins render`` first),
    :class:`acbins.store.StoreError` for a path that is not an acbins store,
    :class:`acbins.store.StoreLocked` while another run writes it. ``workers`` threads
    (default: core count) label in this process unless ``scheduler``/``client`` is given or
    ``engine="cluster"``. Objects that failed to render are skipped (``not_rendered``).
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    t_start = time.perf_counter()
    spec = bin_spec(ny, np_)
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
            delete_labels(path, spec.name)
        create_labels(path, spec.name, label_attrs(spec))
        labelled = set(done_indices(path, spec.name))
        todo = sorted(done - labelled)
        summary.skipped = len(done & labelled)
        tasks = [LabelTask(str(path), spec.name, i) for i in todo]
        summary.timings["setup"] = time.perf_counter() - t_start
        t = time.perf_counter()
        use_dask = client is not None or bool(scheduler) or engine == "cluster"
        runner = _dask_results(tasks, workers, scheduler, client, summary) if use_dask else None
        if runner is None:
            n = eng.default_workers() if workers is None else max(int(workers), 1)
            runner = _thread_results(tasks, n)
            summary.engine, summary.workers = ("serial" if n == 1 else "threads"), n
        else:
            summary.engine = "dask"
        _collect(runner, tasks, summary, progress)
        summary.timings["run"] = time.perf_counter() - t
    summary.seconds = time.perf_counter() - t_start
    if summary.labels:
        summary.labels_per_s = summary.labels / max(summary.seconds, 1e-9)
    return summary


def _few(idx: list[int], k: int = 10) -> str:
    head = ", ".join(str(i) for i in idx[:k])
    return head + (f", ... ({len(idx) - k} more)" if len(idx) > k else "")


def _thread_results(tasks: list[LabelTask], n: int) -> Iterator[tuple[LabelTask, LabelResult]]:
    if n == 1:
        for task in tasks:
            yield task, label_task(task)
        return
    with ThreadPoolExecutor(max_workers=n, thread_name_prefix="acbins-label") as pool:
        futures = {pool.submit(label_task, t): t for t in tasks}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()


def _dask_results(
    tasks: list[LabelTask],
    workers: int | None,
    scheduler: str | None,
    client: Any,
    summary: LabelSummary,
) -> Iterator[tuple[LabelTask, LabelResult]]:
    token = uuid.uuid4().hex[:8]
    with eng.dask_client(workers, scheduler, client=client) as c:
        summary.workers = len(c.nthreads())
        keys = [f"acbins-label-{token}-{t.spec}-{t.index:06d}" for t in tasks]
        for task, res, exc in eng.run_tasks(c, label_task, tasks, keys):
            if res is None:
                msg = f"task did not finish: {type(exc).__name__}: {exc}"
                with contextlib.suppress(Exception):
                    write_failure(task.store, task.index, STAGE_LABEL, msg, spec_name=task.spec)
                res = LabelResult(task.index, False, 0, msg)
            yield task, res


def _collect(
    results: Iterator[tuple[LabelTask, LabelResult]],
    tasks: list[LabelTask],
    summary: LabelSummary,
    progress: bool,
) -> None:
    bar = None
    if progress:
        from rich.progress import TextColumn

        from acbins.cli.console import progress_bar

        bar = progress_bar(False, TextColumn("{task.fields[rate]}"))
        bar_task = bar.add_task(f"label {summary.spec}", total=len(tasks), rate="")
    t0 = time.perf_counter()
    for name in ("read", "compute", "write"):
        summary.timings[name] = 0.0
    with bar if bar is not None else contextlib.nullcontext():
        for _task, res in results:
            if res.ok:
                summary.labelled += 1
                summary.labels += res.labels
            else:
                summary.failed.append(FailedObject(res.index, "", STAGE_LABEL, res.error or ""))
            for name, sec in res.seconds.items():
                summary.timings[name] += sec
            if bar is not None:
                rate = summary.labels / max(time.perf_counter() - t0, 1e-9)
                bar.update(bar_task, advance=1, rate=f"{rate / 1e6:.1f} M labels/s")
    if summary.failed:
        ids = load_ids(summary.store)
        summary.failed = [
            FailedObject(f.index, ids[f.index], f.stage, f.error) for f in summary.failed
        ]


def load_ids(store: Path) -> list[str]:
    """``objects/id`` of the store, in store order."""
    arr = zarr.open_array(LocalStore(store, read_only=True), path="objects/id", mode="r")
    return [str(x) for x in arr[:]]
