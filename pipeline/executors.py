"""In-process executors beside the Dask engine: threads of this process, or spawned worker
processes, for stages whose tasks are arithmetic on stored arrays (labelling) where a cluster's
start costs more than the work. Both yield ``(item, result)`` as items finish; closing the
generator cancels what has not started."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")


def thread_results(
    fn: Callable[[T], R], items: Sequence[T], n: int, name: str = "acbins"
) -> Iterator[tuple[T, R]]:
    """``fn(item)`` for every item in ``n`` threads (in this thread, in order, for ``n == 1``)."""
    if n == 1:
        for item in items:
            yield item, fn(item)
        return
    pool = ThreadPoolExecutor(max_workers=n, thread_name_prefix=name)
    try:
        futures = {pool.submit(fn, item): item for item in items}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()
    finally:  # also on close(): what has not started is cancelled
        pool.shutdown(wait=True, cancel_futures=True)


def process_results(
    batch_fn: Callable[[list[T]], list[R]],
    items: Sequence[T],
    n: int,
    batch: int,
    initializer: Callable[..., None],
    initargs: tuple[Any, ...],
    fallback: Callable[[list[T]], list[R]],
) -> Iterator[tuple[T, R]]:
    """``batch_fn`` over batches of ``batch`` items in ``n`` spawned processes (spawn, not fork:
    the parent may hold zarr's event-loop thread or a GL context), each set up once by
    ``initializer(*initargs)``. A batch whose process died or never started (e.g. a script
    without an ``if __name__ == "__main__"`` guard, which spawn re-imports) is computed here by
    ``fallback``: slower, never wrong."""
    batches = [list(items[i : i + batch]) for i in range(0, len(items), batch)]
    if not batches:
        return
    pool = ProcessPoolExecutor(
        max_workers=min(n, len(batches)),
        mp_context=multiprocessing.get_context("spawn"),
        initializer=initializer,
        initargs=initargs,
    )
    try:
        futures: dict[Future, list[T]] = {pool.submit(batch_fn, b): b for b in batches}
        for fut in as_completed(futures):
            todo = futures[fut]
            try:
                results = fut.result()
            except BrokenProcessPool:
                results = fallback(todo)
            yield from zip(todo, results, strict=True)
    finally:  # also on close(): batches not started are cancelled
        pool.shutdown(wait=True, cancel_futures=True)
