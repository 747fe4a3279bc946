"""`acbins select`, `merge` and `export` on rendered objects (issue 14's aims: select and merge
of a 1000-object store by linking under 10 s; export at least 2,000 views per second per core
to WebDataset).

The stores are bench_label's: 20 objects rendered by `acbins render` (100 views, 1000 grasps,
1024 points) and, for 1000 objects, those 20 objects' shard files hard-linked 50 times
(:func:`benchmarks.bench_label.link_store`), here labelled at y8p4 once. Everything runs in
this process (the default engine of these commands).
"""

from __future__ import annotations

import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

REPEATS = 3


def _timed(fn, repeats: int = REPEATS) -> tuple[float, list[float], object]:
    secs, out = [], None
    for _ in range(repeats):
        os.sync()
        t0 = time.perf_counter()
        out = fn()
        secs.append(time.perf_counter() - t0)
    return statistics.median(secs), secs, out


def _distinct_meshes(path: Path) -> None:
    """Give each linked copy its own mesh digest: the copies share mesh and scale, so merge
    would (rightly) keep each object once, and a 1000-object merge would merge 20."""
    import hashlib

    import numpy as np
    import zarr
    from zarr.storage import LocalStore

    arr = zarr.open_array(LocalStore(path), path="objects/mesh_sha256", mode="r+")
    ids = zarr.open_array(LocalStore(path), path="objects/id", mode="r")[:]
    arr[:] = np.array(
        [hashlib.sha256(str(i).encode()).hexdigest() for i in ids],
        dtype=np.dtypes.StringDType(),
    )


def run() -> list[str]:
    from acbins.curate.export import export_store
    from acbins.curate.operations import SelectFilters, merge_stores, select_store
    from acbins.pipeline.label import run_label
    from acbins.store.validate import validate
    from benchmarks.bench_label import LINKS, N_RENDERED, link_store, rendered_store

    rendered, _ = rendered_store()
    tmp = Path(tempfile.mkdtemp(prefix="acbins-bench-curate-"))
    try:
        big = link_store(rendered, tmp / "big.zarr", LINKS)
        n_big = N_RENDERED * LINKS
        _distinct_meshes(big)
        run_label(big, 8, 4)
        small = tmp / "small.zarr"
        select_store(rendered, small, SelectFilters(exclude_failed=True))
        run_label(small, 8, 4)
        os.sync()
        k = iter(range(10**6))

        def select_all():
            out = tmp / f"sel{next(k)}.zarr"
            s = select_store(big, out, SelectFilters(exclude_failed=True))
            assert s.objects == n_big and s.copied == 0
            return s

        t_sel, sel_secs, s_sel = _timed(select_all)
        # the derived store is valid (10 objects checked, to keep the benchmark short)
        defects = validate(s_sel.path, sample=1, objects=range(0, n_big, n_big // 10))
        assert not defects, [str(d) for d in defects[:5]]
        halves = [tmp / "train.zarr", tmp / "test.zarr"]
        for h, name in zip(halves, ("train", "test"), strict=True):
            select_store(big, h, SelectFilters(split=name))

        def merge_halves():
            out = tmp / f"merge{next(k)}.zarr"
            s = merge_stores(halves, out)
            assert s.objects == n_big, s.objects
            return s

        t_merge, merge_secs, s_merge = _timed(merge_halves)

        def select_views():
            out = tmp / f"views{next(k)}.zarr"
            return select_store(small, out, SelectFilters(min_points=600))

        t_views, _, s_views = _timed(select_views)

        def export(fmt: str):
            def go():
                out = tmp / f"export{next(k)}"
                s = export_store(small, out, format=fmt)
                shutil.rmtree(out)
                return s

            return go

        c0 = os.times()
        t_wds, _, s_wds = _timed(export("webdataset"))
        c1 = os.times()
        cpu_wds = (c1.user - c0.user + c1.system - c0.system) / REPEATS
        t_pq, _, s_pq = _timed(export("parquet"))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    def spread(xs: list[float]) -> str:
        return f"{min(xs):.2f}-{max(xs):.2f} s"

    views = s_wds.views
    rate = views / t_wds
    return [
        "## Curate",
        "",
        f"`select_store` / `merge_stores` / `export_store` (what `acbins select`, `merge` and "
        f"`export` run, in this process), {REPEATS} runs each, median. The {n_big}-object "
        f"store is {N_RENDERED} rendered objects (V=100, G=1000, N=1024) hard-linked "
        f"{LINKS} times and labelled at y8p4 (`benchmarks/bench_curate.py`).",
        "",
        "| operation | objects | shard files linked | objects rewritten | median | spread | "
        "aim |",
        "|---|---:|---:|---:|---:|---:|---|",
        f"| select (all {n_big}, by linking) | {s_sel.objects} | {s_sel.linked} | 0 | "
        f"{t_sel:.2f} s | {spread(sel_secs)} | < 10 s: "
        f"{'met' if t_sel < 10 else 'NOT met'} |",
        f"| merge (two halves of {n_big}) | {s_merge.objects} | {s_merge.linked} | 0 | "
        f"{t_merge:.2f} s | {spread(merge_secs)} | < 10 s: "
        f"{'met' if t_merge < 10 else 'NOT met'} |",
        f"| select --min-points 600 ({N_RENDERED} objects) | {s_views.objects} | "
        f"{s_views.linked} | {s_views.rewritten} | {t_views:.2f} s | | |",
        "",
        f"Export of the {N_RENDERED} rendered objects ({views} views with points, "
        "labels y8p4), one process:",
        "",
        "| format | views | MB | median | views/s | aim |",
        "|---|---:|---:|---:|---:|---|",
        f"| webdataset | {views} | {s_wds.bytes / 1e6:.0f} | {t_wds:.2f} s | {rate:.0f} "
        f"(CPU {cpu_wds:.2f} s a run) | >= 2,000 views/s per core: "
        f"{'met' if rate >= 2000 else 'NOT met'} |",
        f"| parquet | {s_pq.views} | {s_pq.bytes / 1e6:.0f} | {t_pq:.2f} s | "
        f"{s_pq.views / t_pq:.0f} | |",
        "",
    ]
