"""The engine: a Dask client (a local cluster of processes, or an existing cluster), the
per-worker renderer, and the loop that runs one task per object and reports each as it ends.

* Local runs start ``LocalCluster(n_workers=N, threads_per_worker=1, processes=True)``: worker
  processes are spawned (never forked, so no GL context is ever copied), one thread each (a GL
  context belongs to a thread), with ``OPENBLAS_NUM_THREADS=1`` / ``LP_NUM_THREADS=1`` (and
  ``PYOPENGL_PLATFORM`` for the GL backends) set before the worker imports numpy. Measured on
  this 2-core machine: ~0.8 s to start 2 workers, ~1.5 s for their first tasks' imports,
  ~1.5 s to close.
* ``scheduler="tcp://host:8786"`` connects to an existing cluster (dask-jobqueue, dask-kubernetes,
  ``dask scheduler`` + ``dask worker``) and runs the same tasks unchanged; its workers must see
  the source and store paths. Their environment is not this process's to set: a worker's nanny
  sets ``OMP/MKL/OPENBLAS_NUM_THREADS=1`` before it starts the worker (distributed's default
  ``distributed.nanny.pre-spawn-environ``; ``dask worker --no-nanny`` does not), the worker sets
  ``PYOPENGL_PLATFORM`` itself before it imports pyrender (:func:`acbins.render.gl.
  import_pyrender`) and ``LP_NUM_THREADS`` before it makes its first GL context
  (:func:`worker_renderer`), and :func:`check_workers` reports what is still wrong (the
  pipeline warns with it). docs/cluster.md says what a user sets for GL on a cluster.
* Tasks receive paths and ids (never meshes or arrays); each writes its own object's shard and
  records, and is idempotent, so a task lost with its worker is simply run again (``retries``).
"""

from __future__ import annotations

import contextlib
import logging
import os
import resource
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:  # the renderers import trimesh and embree: only workers that render need them
    from acbins.render.backends import Renderer

# Set in every worker before numpy (and Mesa) start their thread pools: one process per core is
# the parallelism; BLAS or llvmpipe threads on top only oversubscribe the cores.
THREAD_ENV = {
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "LP_NUM_THREADS": "1",
}
# Unset in local workers (None removes a variable from distributed's pre-spawn-environ, whose
# default sets it to 64 kB): setting it at all turns off glibc's adaptive mmap threshold, so
# every numpy temporary above 128 kB (a view's rays, depths, points) is a fresh mmap and its
# pages fault in again, view after view. Measured here (mug-20k, 600 views, one process): the
# whole render task 8.0 ms a view without it, 10.1 ms with it (ray casting 3.4 -> 4.5 ms,
# back-projection 0.34 -> 0.88 ms). docs/cluster.md says how to unset it on a cluster.
UNSET_ENV = ("MALLOC_TRIM_THRESHOLD_",)
DEFAULT_RETRIES = 2
# How long a run that ends early (stopped, interrupted) waits for its cancelled tasks that are
# still running on workers: Dask cannot stop a running task, and one that ends after the
# driver released the store's lock would write beside the next run.
CANCEL_WAIT_S = 120.0

T = TypeVar("T")
R = TypeVar("R")


def default_workers() -> int:
    """The number of cores this process may run on (the default worker count)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not on Linux
        return max(os.cpu_count() or 1, 1)


def worker_env(backend: str | None = None) -> dict[str, str]:
    """Environment of a local worker process: one thread for BLAS/OpenMP/llvmpipe, and the GL
    platform for a ``pyrender-<platform>`` backend (it must be set before pyrender is
    imported)."""
    env = dict(THREAD_ENV)
    if backend and backend.startswith("pyrender-"):
        env["PYOPENGL_PLATFORM"] = backend.removeprefix("pyrender-")
    return env


@contextlib.contextmanager
def dask_client(
    workers: int | None = None,
    scheduler: str | None = None,
    *,
    backend: str | None = None,
    client: Any = None,
) -> Iterator[Any]:
    """A ``distributed.Client``: ``client`` itself when given (the caller owns it), else one
    connected to ``scheduler``, else a new local cluster of ``workers`` processes (default: the
    core count) with one thread each. Everything this made is closed on exit."""
    if client is not None:
        yield client
        return
    from distributed import Client

    if scheduler:
        with Client(scheduler, timeout="30s") as c:
            yield c
        return
    with local_cluster(workers, backend=backend) as cluster, Client(cluster) as c:
        yield c


# The local cluster's dashboard shows the workers, their folders and the tasks: it listens on
# the loopback interface only unless this environment variable names another address (e.g.
# "0.0.0.0:8787" to expose it on every interface; see docs/cluster.md).
DASHBOARD_ENV = "ACBINS_DASHBOARD"
DASHBOARD_DEFAULT = "127.0.0.1:0"  # loopback, any free port


def dashboard_address() -> str:
    """Where the local cluster's dashboard listens: ``$ACBINS_DASHBOARD``, else loopback on any
    free port (never every interface unless asked)."""
    return os.environ.get(DASHBOARD_ENV) or DASHBOARD_DEFAULT


@contextlib.contextmanager
def local_cluster(workers: int | None = None, *, backend: str | None = None) -> Iterator[Any]:
    """A ``LocalCluster`` of ``workers`` spawned processes, one thread each, with
    :func:`worker_env` and without :data:`UNSET_ENV`, its scheduler and dashboard on the
    loopback interface (:func:`dashboard_address`; no fixed port is claimed)."""
    import dask
    from distributed import LocalCluster

    n = default_workers() if workers is None else int(workers)
    if n < 1:
        raise ValueError(f"workers must be >= 1, got {n}")
    env = worker_env(backend)
    pre_spawn = {
        **dask.config.get("distributed.nanny.pre-spawn-environ", {}),
        **env,
        **dict.fromkeys(UNSET_ENV),
    }
    saved = dict(os.environ)
    try:
        # pre-spawn: in the environment the process starts with, i.e. before numpy is imported.
        # The nanny sets these in this (the driver's) environment to do so; restored below.
        with dask.config.set({"distributed.nanny.pre-spawn-environ": pre_spawn}):
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=dashboard_address(),
                env=env,
                # task errors reach the driver through their futures and the failure records;
                # what is left at ERROR is shutdown chatter (heartbeats racing the close)
                silence_logs=logging.CRITICAL,
            )
    finally:
        os.environ.clear()
        os.environ.update(saved)
    with cluster:
        yield cluster


def run_tasks(
    client: Any,
    fn: Callable[[T], R],
    items: Sequence[T],
    keys: Sequence[str],
    *,
    retries: int = DEFAULT_RETRIES,
) -> Iterator[tuple[T, R | None, BaseException | None]]:
    """Run ``fn(item)`` for every item on the cluster, one task each under its explicit key;
    yield ``(item, result, None)`` or ``(item, None, error)`` as each one ends (in completion
    order). ``error`` is what escaped the task, e.g. ``KilledWorker`` when its worker died more
    often than the scheduler allows; a worker lost once is retried by Dask (``retries``)."""
    from distributed import as_completed

    if len(items) != len(keys):
        raise ValueError("one key per item")
    if not items:
        return
    futures = client.map(fn, list(items), key=list(keys), retries=retries, pure=False)
    item_of = {f.key: it for f, it in zip(futures, items, strict=True)}
    try:
        for fut in as_completed(futures):
            item = item_of[fut.key]
            if fut.status == "finished":
                yield item, fut.result(), None
            else:
                exc = fut.exception()
                yield item, None, exc if exc is not None else RuntimeError(fut.status)
            fut.release()
    finally:
        undone = [f for f in futures if not f.done()]
        if undone:
            client.cancel(undone)
            wait_until_not_running(client, {str(f.key) for f in undone})


def _executing_keys(dask_worker: Any) -> list[str]:
    # a cancelled task stays in ``executing`` until its thread returns
    return [str(ts.key) for ts in dask_worker.state.executing]


def wait_until_not_running(client: Any, keys: set[str], timeout: float = CANCEL_WAIT_S) -> bool:
    """Block until no worker of ``client`` still runs a task of ``keys`` (cancelled ones run to
    their end), at most ``timeout`` seconds; True when none does. Never raises: it runs while
    another error may be on its way out."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            running = client.run(_executing_keys, on_error="ignore")
        except Exception:  # the cluster is going away: nothing left to wait for
            return True
        busy = keys.intersection(k for ks in running.values() for k in ks)
        if not busy:
            return True
        if time.monotonic() > deadline:
            logging.getLogger(__name__).warning(
                "%d cancelled tasks still run after %.0f s: %s", len(busy), timeout,
                ", ".join(sorted(busy)[:5]),
            )
            return False
        time.sleep(0.05)


def client_mapper(client: Any, prefix: str) -> Callable[[Callable[[str], R], list[str]], list[R]]:
    """A ``mapper(fn, xs)`` running ``fn`` over ``xs`` on the cluster (keys ``prefix-<k>``),
    results in input order; for :func:`acbins.pipeline.plan.plan_source`."""

    def mapper(fn: Callable[[str], R], xs: list[str]) -> list[R]:
        if not xs:
            return []
        keys = [f"{prefix}-{k:06d}" for k in range(len(xs))]
        futures = client.map(fn, xs, key=keys, retries=DEFAULT_RETRIES, pure=False)
        try:
            return client.gather(futures)
        finally:
            client.cancel(futures)

    return mapper


# --- in the worker --------------------------------------------------------------------------

_local = threading.local()
_made = 0  # renderers made in this process (a worker makes one per backend and size)


def worker_renderer(backend: str, width: int, height: int) -> Renderer:
    """This thread's renderer for ``(backend, width, height)``, made on first use and reused by
    every later task on it (a GL context belongs to its thread; a Dask worker has one)."""
    global _made
    cache: dict[tuple[str, int, int], Renderer] = _local.__dict__.setdefault("renderers", {})
    key = (backend, int(width), int(height))
    r = cache.get(key)
    if r is None:
        if backend.startswith("pyrender-"):
            # llvmpipe reads LP_NUM_THREADS when its first context is made (here), not when
            # numpy starts: so a worker that someone else started still renders on one thread.
            os.environ.setdefault("LP_NUM_THREADS", THREAD_ENV["LP_NUM_THREADS"])
        from acbins.render.backends import make_renderer

        r = make_renderer(backend, width, height)
        cache[key] = r
        _made += 1
    return r


def worker_env_problems(backend: str | None = None) -> list[str]:
    """What in this (worker) process's environment works against a run with ``backend``: a
    BLAS/OpenMP thread variable other than 1 (they only take effect when set before numpy
    starts, so the process that starts the worker must set them), and OpenGL already imported
    for another platform than a ``pyrender-<platform>`` backend needs (such a worker cannot make
    that renderer: every object it renders fails)."""
    out = [
        f"{name}={os.environ.get(name)!r} (want {want!r}: set it where the worker is started)"
        for name, want in THREAD_ENV.items()
        if name != "LP_NUM_THREADS" and os.environ.get(name) != want
    ]
    if backend and backend.startswith("pyrender-"):
        platform = backend.removeprefix("pyrender-")
        current = os.environ.get("PYOPENGL_PLATFORM")
        if "OpenGL" in sys.modules and current != platform:
            out.append(
                f"OpenGL is already imported with PYOPENGL_PLATFORM={current!r}, so this worker "
                f"cannot render with {backend!r} (restart it, or give it "
                f"PYOPENGL_PLATFORM={platform})"
            )
    return out


def check_workers(client: Any, backend: str | None = None) -> dict[str, list[str]]:
    """:func:`worker_env_problems` of every worker of ``client``'s cluster, for the workers
    that have any (address -> problems); empty when all are set up for ``backend``."""
    found = client.run(worker_env_problems, backend)
    return {w: p for w, p in sorted(found.items()) if p}


def renderers_made() -> int:
    """How many renderers this process has made (for tests and the summary)."""
    return _made


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far, MiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def worker_name() -> str:
    """``host:pid`` of this process."""
    return f"{socket.gethostname()}:{os.getpid()}"
