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
import math
import multiprocessing
import shutil
import threading
import time
import uuid
from collections.abc import Generator, Iterator
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import zarr
from zarr.core.buffer import default_buffer_prototype
from zarr.storage import LocalStore

from acbins import conventions
from acbins.bins import MAX_BINS_PER_AXIS, BinSpec
from acbins.errors import AcbinsError
from acbins.pipeline.engine import default_workers
from acbins.pipeline.summary import RunSummary
from acbins.store import (
    create_labels,
    done_indices,
    failures,
    layout,
    load_attrs,
    store_lock,
    write_failure,
)
from acbins.store.errors import is_store_write_error, stopped
from acbins.store.shards import ShardFile
from acbins.store.writer import LabelWriter

if TYPE_CHECKING:
    from acbins.pipeline.render import FailedObject

Engine = Literal["auto", "threads", "processes", "cluster"]
ENGINES: tuple[str, ...] = ("auto", "threads", "processes", "cluster")
LABEL_SOURCE = "views/grasps"
# From this many objects to label (V=100, G=1000: ~5 s in one process here), "auto" spawns one
# worker process per core: their start (~1-1.5 s: interpreters, numpy, zarr) is then a small
# part of the run (1000 objects: 33 M labels/s on 2 processes). Below it, one thread per core.
PROCESS_MIN_OBJECTS = 1000
PROCESS_BATCH = 8  # objects per submitted process task: one result message per 8 objects


def _stage_label() -> str:
    # imported when a failure is recorded: pipeline.stages imports the renderers (~1.2 s)
    from acbins.pipeline.stages import STAGE_LABEL

    return STAGE_LABEL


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


# --- the arithmetic ---------------------------------------------------------------------------


_TWO_PI = 2.0 * math.pi
_BELOW_TWO_PI = float(np.nextafter(_TWO_PI, 0.0))
# Grasps per block: numpy's per-call overhead (~40 ufunc calls a block) is amortised above ~16k,
# and the work rows of 32k stay in cache (measured: benchmarks/bench_label.py).
BLOCK = 32768

# Error budget of the float32 path (see _fast_block), with stored float32 quaternions taken as
# exact. The float32 approach a' = |q|^2 a (two products and a sum per component) deviates from
# the true direction by at most ~1e-6 rad; numpy's float32 arctan2 (SIMD or libm) is within a
# few ulp (< 1e-6 rad); float64 BinSpec is within ~1e-8 rad of the truth (arccos near the poles).
# Measured over 2M random quaternions of norms 1e-3..1e3 (benchmarks/bench_label.py checks it
# again): pitch error <= 3.9e-7 rad, yaw error <= 5.4e-7 rad * |q|^2 / rho: the budget below is
# ~30x that. F_ERR covers float32 rounding of f = angle * bins / range (f <= 255: < 3e-5).
_C_DIR = 5e-6  # rad, direction error of a' relative to |q|^2 (yaw error: this * |q|^2 / rho)
_C_FN = 1e-5  # rad, arctan2 and angle rounding
_F_ERR = 1e-4  # bins
_S_RANGE = (1e-30, 1e30)  # |q|^2 outside: float32 squares could under/overflow: float64 path


class _Scratch(threading.local):
    """Per-thread work rows, reused across blocks and calls: a fresh temporary per operation
    (the obvious numpy code) made labelling 4x slower, in allocation and memory traffic."""

    def __init__(self) -> None:
        self.rows = np.empty((9, BLOCK))
        self.mask = np.empty(BLOCK, dtype=bool)
        self.rows32 = np.empty((7, BLOCK), dtype=np.float32)
        self.masks = np.empty((3, BLOCK), dtype=bool)  # two for _fast_block, one for its result


_scratch = _Scratch()


def _exact_block(g: np.ndarray, spec: BinSpec, out: np.ndarray) -> None:
    """Labels of the poses ``g (n, 7)`` (n <= BLOCK) into ``out (n, 2)`` uint8: the operations
    of ``BinSpec.label_poses(pose_from_7(g))`` in their order, in float64, in place (so equal
    to it bit for bit). Raises ``ValueError`` for a zero or non-finite quaternion."""
    n = len(g)
    w, x, y, z, ax, ay, az, t, u = (r[:n] for r in _scratch.rows)
    mask = _scratch.mask[:n]
    np.copyto(w, g[:, 3])
    np.copyto(x, g[:, 4])
    np.copyto(y, g[:, 5])
    np.copyto(z, g[:, 6])
    # matrix_from_quat: q / linalg.norm(q) (its sum is sequential for 4 terms)
    np.multiply(w, w, out=u)
    np.multiply(x, x, out=t)
    u += t
    np.multiply(y, y, out=t)
    u += t
    np.multiply(z, z, out=t)
    u += t
    np.sqrt(u, out=u)
    lo, hi = u.min(), u.max()  # NaN propagates into both
    if not (lo > 0 and hi < math.inf):
        raise ValueError("camera-frame grasps hold zero or non-finite quaternions")
    w /= u
    x /= u
    y /= u
    z /= u
    # the third column of R: 2(xz + wy), 2(yz - wx), 1 - 2(x^2 + y^2)
    np.multiply(x, z, out=ax)
    np.multiply(w, y, out=t)
    ax += t
    ax *= 2
    np.multiply(y, z, out=ay)
    np.multiply(w, x, out=t)
    ay -= t
    ay *= 2
    np.multiply(x, x, out=az)
    np.multiply(y, y, out=t)
    az += t
    az *= 2
    np.subtract(1, az, out=az)
    # BinSpec._unit: b = a / max|a_i|, u_z = b_z / |b| (w, x, y, z are free now)
    np.abs(ax, out=u)
    np.abs(ay, out=t)
    np.maximum(u, t, out=u)
    np.abs(az, out=t)
    np.maximum(u, t, out=u)
    np.divide(ax, u, out=w)
    np.divide(ay, u, out=x)
    np.divide(az, u, out=y)
    np.multiply(w, w, out=z)
    np.multiply(x, x, out=t)
    z += t
    np.multiply(y, y, out=t)
    z += t
    np.sqrt(z, out=z)
    np.divide(y, z, out=z)
    np.clip(z, -1.0, 1.0, out=z)
    np.arccos(z, out=z)  # pitch
    # min(floor(np * pitch / pi), np - 1): the values are >= 0, where the uint8 cast truncates
    # exactly as floor does, and min commutes with floor at the integer np - 1
    z *= spec.np
    z /= math.pi
    np.minimum(z, spec.np - 1, out=z)
    out[:, 0] = z
    ax += 0.0  # signed zeros read as +0, as in BinSpec.angles
    ay += 0.0
    np.arctan2(ay, ax, out=t)
    # mod(t, 2pi) for t in (-pi, pi] is t + 2pi where t < 0: added as t + 2pi * (t < 0), the
    # same sum there and + 0.0 elsewhere (a masked add is 40x slower on mixed masks)
    np.less(t, 0.0, out=mask)
    np.multiply(mask, _TWO_PI, out=u)
    t += u
    np.minimum(t, _BELOW_TWO_PI, out=t)  # == where(yaw >= 2pi, below 2pi, yaw)
    t *= spec.ny
    t /= _TWO_PI
    np.minimum(t, spec.ny - 1, out=t)
    out[:, 1] = t


def _fast_block(g: np.ndarray, spec: BinSpec, out: np.ndarray, unsure: np.ndarray) -> None:
    """float32 labels of the poses ``g (n, 7)`` into ``out (n, 2)``, and in ``unsure (n,)`` the
    rows whose label the float32 error budget cannot vouch for: within it of a bin edge (the
    seam and the poles included), a yaw too ill-conditioned near a pole, or a quaternion whose
    squared norm is out of float32's comfortable range (zero and non-finite ones included).
    Everywhere else the label is the float64 one: the float32 angle is within the budget of the
    float64 angle, and no edge lies within the budget."""
    # |q|^2 out of float32's range over/underflows (and casts NaN); those rows are unsure and
    # relabelled in float64, which warns, or raises, for what is really wrong
    with np.errstate(all="ignore"):
        _fast_block_body(g, spec, out, unsure)


def _fast_block_body(g: np.ndarray, spec: BinSpec, out: np.ndarray, unsure: np.ndarray) -> None:
    n = len(g)
    w, x, y, z, ax, ay, t = (r[:n] for r in _scratch.rows32[:7])
    m = _scratch.masks[0, :n]
    np.copyto(w, g[:, 3])
    np.copyto(x, g[:, 4])
    np.copyto(y, g[:, 5])
    np.copyto(z, g[:, 6])
    # a' = |q|^2 a: [2(xz + wy), 2(yz - wx), (w^2 + z^2) - (x^2 + y^2)]; no normalisation, as
    # the angles do not depend on the length
    np.multiply(x, z, out=ax)
    np.multiply(w, y, out=t)
    ax += t
    ax *= 2
    np.multiply(y, z, out=ay)
    np.multiply(w, x, out=t)
    ay -= t
    ay *= 2
    w *= w
    x *= x
    y *= y
    z *= z
    w += z
    x += y
    np.subtract(w, x, out=z)  # a'_z
    w += x  # |q|^2
    np.multiply(ax, ax, out=t)
    np.multiply(ay, ay, out=y)
    t += y
    np.sqrt(t, out=t)  # rho = |a'_xy|
    # pitch as atan2(rho, a'_z): well conditioned at the poles too, unlike arccos
    np.arctan2(t, z, out=y)
    y *= np.float32(spec.np / math.pi)
    np.minimum(y, np.float32(spec.np - 1), out=x)
    out[:, 0] = x  # >= 0: the uint8 cast truncates as floor does
    np.rint(y, out=x)
    x -= y
    np.abs(x, out=x)
    np.less(x, np.float32(spec.np / math.pi * (_C_DIR + _C_FN) + _F_ERR), out=unsure)
    np.arctan2(ay, ax, out=ax)
    np.less(ax, 0, out=m)
    np.multiply(m, np.float32(_TWO_PI), out=y)  # branch-free: a masked add is 40x slower
    ax += y
    ax *= np.float32(spec.ny / _TWO_PI)
    np.minimum(ax, np.float32(spec.ny - 1), out=x)
    out[:, 1] = x
    # yaw: unsure where (distance to an edge - rounding) * rho < (ny / 2pi) C_DIR |q|^2
    k = spec.ny / _TWO_PI
    np.rint(ax, out=x)
    x -= ax
    np.abs(x, out=x)
    x -= np.float32(_F_ERR + k * _C_FN)
    x *= t
    np.multiply(w, np.float32(k * _C_DIR), out=y)
    np.less(x, y, out=m)
    unsure |= m
    np.greater(w, np.float32(_S_RANGE[0]), out=m)
    m2 = _scratch.masks[1, :n]
    np.less(w, np.float32(_S_RANGE[1]), out=m2)
    m &= m2  # False for NaN too
    np.logical_not(m, out=m)
    unsure |= m


def compute_labels(grasps7: np.ndarray, spec: BinSpec) -> np.ndarray:
    """``[c_pitch, c_yaw]`` uint8 ``(..., 2)`` of camera-frame grasps ``(..., 7)`` (translation,
    quaternion w, x, y, z): exactly ``spec.label_poses(pose_from_7(grasps7))``.

    float32 arithmetic labels every grasp whose approach lies clearly inside a bin; the few
    (~0.1-0.5%) within float32's error budget of an edge are relabelled with the float64
    operations of :func:`acbins.se3.matrix_from_quat` and :meth:`acbins.bins.BinSpec.angles`
    in their order, bit for bit. Raises ``ValueError`` for a zero or non-finite quaternion."""
    g = np.asarray(grasps7)
    if g.ndim < 1 or g.shape[-1] != 7:
        raise ValueError(f"grasps must have shape (..., 7), got {g.shape}")
    flat = g.reshape(-1, 7)
    out = np.empty((len(flat), 2), dtype=np.uint8)
    for s in range(0, len(flat), BLOCK):
        blk, o = flat[s : s + BLOCK], out[s : s + BLOCK]
        u = _scratch.masks[2, : len(blk)]
        _fast_block(blk, spec, o, u)
        redo = np.flatnonzero(u)
        if redo.size:
            fixed = np.empty((redo.size, 2), dtype=np.uint8)
            _exact_block(blk[redo], spec, fixed)
            o[redo] = fixed
    return out.reshape((*g.shape[:-1], 2))


def compute_labels_exact(grasps7: np.ndarray, spec: BinSpec) -> np.ndarray:
    """:func:`compute_labels` with float64 for every grasp (what the float32 path must equal)."""
    g = np.asarray(grasps7)
    if g.ndim < 1 or g.shape[-1] != 7:
        raise ValueError(f"grasps must have shape (..., 7), got {g.shape}")
    flat = g.reshape(-1, 7)
    out = np.empty((len(flat), 2), dtype=np.uint8)
    for s in range(0, len(flat), BLOCK):
        _exact_block(flat[s : s + BLOCK], spec, out[s : s + BLOCK])
    return out.reshape((*g.shape[:-1], 2))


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

    def __init__(self, store: str | Path, spec: str, *, ids: list[str] | None = None) -> None:
        self.store = str(store)
        self.spec_name = spec
        self.spec = BinSpec.parse(spec)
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
                write_failure(self.store, index, _stage_label(), exc, spec_name=self.spec_name)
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
        write_failure(task.store, task.index, _stage_label(), exc, spec_name=task.spec)
        return LabelResult(task.index, False, 0, f"{type(exc).__name__}: {exc}")
    return labeller(task.index)


# A worker process's labeller, made once by _init_process (ProcessPoolExecutor's initializer).
_process_labeller: Labeller | None = None


def _init_process(store: str, spec: str, ids: list[str]) -> None:
    global _process_labeller
    _process_labeller = Labeller(store, spec, ids=ids)


def _label_batch(indices: list[int]) -> list[LabelResult]:
    assert _process_labeller is not None, "worker not initialised"
    return [_process_labeller(i) for i in indices]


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
    if n == 1:
        for task in tasks:
            yield task, labeller(task.index)
        return
    pool = ThreadPoolExecutor(max_workers=n, thread_name_prefix="acbins-label")
    try:
        futures = {pool.submit(labeller, t.index): t for t in tasks}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()
    finally:  # also on close(): what has not started is cancelled
        pool.shutdown(wait=True, cancel_futures=True)


def _process_results(
    tasks: list[LabelTask], n: int, ids: list[str]
) -> Iterator[tuple[LabelTask, LabelResult]]:
    """Results from ``n`` spawned worker processes (spawn, not fork: the parent may hold
    zarr's event-loop thread, or a GL context), each with one :class:`Labeller`, fed
    ``PROCESS_BATCH`` objects a task. Batches whose process died or never started (e.g. a
    script without an ``if __name__ == "__main__"`` guard, which spawn re-imports) are
    labelled here instead: slower, never wrong."""
    if not tasks:
        return
    store, spec = tasks[0].store, tasks[0].spec
    batches = [tasks[i : i + PROCESS_BATCH] for i in range(0, len(tasks), PROCESS_BATCH)]
    local: Labeller | None = None
    pool = ProcessPoolExecutor(
        max_workers=min(n, len(batches)),
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_init_process,
        initargs=(store, spec, ids),
    )
    try:
        futures: dict[Future, list[LabelTask]] = {
            pool.submit(_label_batch, [t.index for t in b]): b for b in batches
        }
        for fut in as_completed(futures):
            batch = futures[fut]
            try:
                results = fut.result()
            except BrokenProcessPool:
                local = local or Labeller(store, spec, ids=ids)
                results = [local(t.index) for t in batch]
            yield from zip(batch, results, strict=True)
    finally:  # also on close(): batches not started are cancelled
        pool.shutdown(wait=True, cancel_futures=True)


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
        keys = [f"acbins-label-{token}-{t.spec}-{t.index:06d}" for t in tasks]
        for task, res, exc in eng.run_tasks(c, label_task, tasks, keys):
            if res is None:
                msg = f"task did not finish: {type(exc).__name__}: {exc}"
                with contextlib.suppress(Exception):
                    write_failure(task.store, task.index, _stage_label(), msg, spec_name=task.spec)
                res = LabelResult(task.index, False, 0, msg)
            yield task, res


def _collect(
    results: Generator[tuple[LabelTask, LabelResult], None, None],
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
    failed: list[tuple[int, str]] = []
    with bar if bar is not None else contextlib.nullcontext():
        for _task, res in results:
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
            if bar is not None:
                rate = summary.labels / max(time.perf_counter() - t0, 1e-9)
                bar.update(bar_task, advance=1, rate=f"{rate / 1e6:.1f} M labels/s")
    if failed:
        from acbins.pipeline.render import FailedObject  # imports the renderers: only here

        ids = load_ids(summary.store)
        stage = _stage_label()
        summary.failed = [FailedObject(i, ids[i], stage, err) for i, err in sorted(failed)]


def load_ids(store: Path) -> list[str]:
    """``objects/id`` of the store, in store order."""
    arr = zarr.open_array(LocalStore(store, read_only=True), path="objects/id", mode="r")
    return [str(x) for x in arr[:]]
