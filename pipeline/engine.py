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
  the source and store paths, and should set the thread variables above themselves.
* Tasks receive paths and ids (never meshes or arrays); each writes its own object's shard and
  records, and is idempotent, so a task lost with its worker is simply run again (``retries``).
"""

from __future__ import annotations

import contextlib
import logging
import os
import resource
import socket
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from acbins.render.backends import Renderer, make_renderer

# Set in every worker before numpy (and Mesa) start their thread pools: one process per core is
# the parallelism; BLAS or llvmpipe threads on top only oversubscribe the cores.
THREAD_ENV = {
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "LP_NUM_THREADS": "1",
}
DEFAULT_RETRIES = 2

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


@contextlib.contextmanager
def local_cluster(workers: int | None = None, *, backend: str | None = None) -> Iterator[Any]:
    """A ``LocalCluster`` of ``workers`` spawned processes, one thread each, with
    :func:`worker_env`; no dashboard port is claimed (``:0``, any free one)."""
    import dask
    from distributed import LocalCluster

    n = default_workers() if workers is None else int(workers)
    if n < 1:
        raise ValueError(f"workers must be >= 1, got {n}")
    env = worker_env(backend)
    pre_spawn = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), **env}
    saved = dict(os.environ)
    try:
        # pre-spawn: in the environment the process starts with, i.e. before numpy is imported.
        # The nanny sets these in this (the driver's) environment to do so; restored below.
        with dask.config.set({"distributed.nanny.pre-spawn-environ": pre_spawn}):
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",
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
        client.cancel([f for f in futures if not f.done()])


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
        r = make_renderer(backend, width, height)
        cache[key] = r
        _made += 1
    return r


def renderers_made() -> int:
    """How many renderers this process has made (for tests and the summary)."""
    return _made


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far, MiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def worker_name() -> str:
    """``host:pid`` of this process."""
    return f"{socket.gethostname()}:{os.getpid()}"
