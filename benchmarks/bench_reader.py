"""The training reader (`acbins.data.ViewDataset`): items per second from one process, in
:class:`ShardSampler` order, on rendered objects (100 views, 1000 grasps, 1024 points), with the
labels read from the store and computed from views/grasps; and through a DataLoader, with plain
and with worker-aware batches."""

from __future__ import annotations

import statistics
import time

REPEATS = 3


def _epoch(ds, order) -> tuple[float, float]:
    """(items per wall second, items per CPU second of this process) over one pass."""
    t, c = time.perf_counter(), time.process_time()
    for k in order:
        ds[k]
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    return len(order) / wall, len(order) / max(cpu, 1e-9)


def run() -> list[str]:
    from torch.utils.data import DataLoader

    from acbins.bins import BinSpec
    from acbins.data import ShardBatchSampler, ShardSampler, ViewDataset
    from acbins.pipeline.label import run_label
    from benchmarks.bench_label import rendered_store

    store, _ = rendered_store()
    run_label(store, 8, 4, workers=1)  # y8p4 stored; y16p8 is not
    rows = []
    for spec, what in (("y8p4", "stored labels"), ("y16p8", "labels computed from grasps")):
        res = []
        for r in range(REPEATS):
            # a cold cache
            ds = ViewDataset(store, spec=BinSpec.parse(spec), k=64, split=None, seed=r)
            res.append(_epoch(ds, list(ShardSampler(ds, seed=r))))
        wall = statistics.median(x[0] for x in res)
        cpu = statistics.median(x[1] for x in res)
        rows.append(f"| `{spec}`, {what} | {len(ds)} | {wall:.0f} | {cpu:.0f} |")
    ds = ViewDataset(store, spec=BinSpec(8, 4), k=64, split=None)
    loaders = [
        (
            f"{w} workers",
            DataLoader(ds, batch_size=32, sampler=ShardSampler(ds, seed=0), num_workers=w),
        )
        for w in (0, 2)
    ]
    # batch i from worker i % 2's own objects, so each object is decoded by one worker
    aware = ShardBatchSampler(ShardSampler(ds, seed=0), 32, 2)
    loaders.append(
        ("2 workers, worker-aware batches", DataLoader(ds, batch_sampler=aware, num_workers=2))
    )
    loader_rates = []
    for what, dl in loaders:
        t = time.perf_counter()
        n = sum(len(b["object"]) for b in dl)
        loader_rates.append((what, n / (time.perf_counter() - t)))
    return [
        "## Training reader",
        "",
        f"`ViewDataset(store, spec, k=64)` items in `ShardSampler` order, {REPEATS} epochs each "
        "from a cold cache, median; one item is one view: its 1024 centred points, 64 "
        "positives and 64 negatives as 4x4 poses, their bins and the view's bin counts. The "
        "store: the 20 rendered objects of the label benchmark. Aim: 2,000 items/s from one "
        "process.",
        "",
        "| labels | items | items/s (wall) | items per CPU s |",
        "|---|---:|---:|---:|",
        *rows,
        "",
        "DataLoader, batch 32, `y8p4`, one epoch including worker start: "
        + ", ".join(f"{w} {r:.0f} items/s" for w, r in loader_rates)
        + " (the DataLoader deals consecutive batches to different workers, so with plain "
        "batches each worker decodes most objects itself; `ShardBatchSampler` gives worker "
        "`i % 2` batch `i` from its own objects).",
        "",
    ]
