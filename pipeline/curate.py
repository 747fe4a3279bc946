"""The curation commands on the engine: :func:`curate_mapper` gives :mod:`acbins.curate` a
``mapper(fn, items)`` that runs its per-object (per-shard) tasks on Dask workers.

Curation's per-object work is small (rewriting one object's view shards, writing one export
shard), and a local cluster costs ~4 s of start and shutdown here, so the default (``workers``
None or 1, no ``scheduler``) runs the tasks in this process; ``workers=N`` starts a local
cluster of N processes (:func:`acbins.pipeline.engine.dask_client`), ``scheduler`` uses an
existing cluster, whose workers must see the store paths. Linking shard files and copying
records stay in the driver: they are file-system calls, not computation.
"""

from __future__ import annotations

import contextlib
import uuid
from collections.abc import Iterator

from acbins.curate.derive import Mapper, local_mapper
from acbins.pipeline.engine import client_mapper, dask_client


@contextlib.contextmanager
def curate_mapper(
    workers: int | None = None, scheduler: str | None = None, *, prefix: str = "curate"
) -> Iterator[Mapper]:
    """A mapper for :mod:`acbins.curate`: in this process, or on a Dask cluster (a local one
    of ``workers`` processes, or the one at ``scheduler``); the cluster closes on exit."""
    if scheduler is None and (workers is None or workers <= 1):
        yield local_mapper
        return
    with dask_client(workers, scheduler) as client:
        # keys unique per run: a cluster shared by several runs must not mix their tasks
        yield client_mapper(client, f"{prefix}-{uuid.uuid4().hex[:8]}")
