"""`acbins label` end to end (read views/grasps, label, write labels and done-records) per engine,
the arithmetic alone, the float32 path's error budget, and the format-1.2 layout of
views/grasps against 1.1's for the render stage's write and the labeller's read.

The store is rendered objects (`acbins synth` + `acbins render`, 100 views, 1000 grasps, 1024
points), each written ``TILE`` times under new ids, so that a run is long enough to time.
:func:`rendered_store` is shared with bench_reader (built once per `make bench`).
"""

from __future__ import annotations

import atexit
import dataclasses
import functools
import math
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

N_RENDERED = 20
TILE = 5  # -> 100 objects, 10 M labels
LINKS = 50  # -> 1000 objects, 100 M labels (hard links: no disk)
REPEATS = 3


@functools.cache
def rendered_store() -> tuple[Path, Path]:
    """(20 rendered objects, the same objects 5 times): two stores in a temporary folder that
    lives until the process exits."""
    from acbins.pipeline.render import run_render
    from acbins.synth.build import synth_folder

    tmp = Path(tempfile.mkdtemp(prefix="acbins-bench-label-"))
    atexit.register(shutil.rmtree, tmp, True)
    synth_folder(tmp / "src", objects=N_RENDERED, seed=0)
    s = run_render(tmp / "src", tmp / "rendered.zarr", {"seed": 0})
    assert s.done == s.objects == N_RENDERED and not s.failed, s.as_dict()
    tiled = tmp / "tiled.zarr"
    copy_store(tmp / "rendered.zarr", tiled, TILE)
    os.sync()  # the stores' write-back would otherwise land in the first label runs
    return tmp / "rendered.zarr", tiled


def _object_data(st, i: int) -> dict[str, np.ndarray]:
    v, g = st.views(i), st.grasps(i)
    return dict(
        pose=g.pose,
        success=g.success,
        camera_pose=v.camera_pose,
        points=v.points,
        n_points=v.n_points,
        grasps7=v.grasps7,
    )


def _repeated_store(src: Path, dst: Path, reps: int, tag: str, objects: int | None = None):
    """A new, empty store ``dst`` with ``src``'s settings and its first ``objects`` (default
    all) objects ``reps`` times, ids suffixed ``_{tag}{r}``: (src store, objects, table)."""
    import acbins.store as S

    st = S.open(src)
    n = st.n_objects if objects is None else objects
    t = st.objects
    table = [
        (f"{t.id[i]}_{tag}{r}", t.category[i], t.mesh_sha256[i], t.split[i], float(t.scale[i]))
        for r in range(reps)
        for i in range(n)
    ]
    shutil.rmtree(dst, ignore_errors=True)
    S.create_store(dst, settings=st.attrs.settings, objects=table)
    return st, n, table


def copy_store(src: Path, dst: Path, reps: int, objects: int | None = None) -> list[float]:
    """Write ``objects`` (default all) of ``src`` ``reps`` times into a new store ``dst`` with
    this code's layout; returns each write_object's seconds."""
    import acbins.store as S

    st, n, _ = _repeated_store(src, dst, reps, "copy", objects)
    secs = []
    for i in range(n):
        d = _object_data(st, i)
        for r in range(reps):
            t0 = time.perf_counter()
            S.write_object(dst, r * n + i, S.ObjectData(**d))
            secs.append(time.perf_counter() - t0)
    return secs


def link_store(src: Path, dst: Path, reps: int) -> Path:
    """A store of ``src``'s objects ``reps`` times, its data shards hard links to ``src``'s
    (one file per object and array, so a copy is a link: no disk, seconds to make) and its
    done-records copies with the new index and id. For timing labelling at Acronym-like store
    sizes; the page cache holds the 20 source objects' files either way."""
    import json

    from acbins.store import layout, records

    _, n, table = _repeated_store(src, dst, reps, "link")
    names = [a.name for a in layout.data_arrays(1, 1, 1, 1)]
    for i in range(n):
        rec = json.loads((src / layout.record_key(layout.DONE, i) / "zarr.json").read_bytes())
        for r in range(reps):
            k = r * n + i
            for name in names:
                base = src / name / "c" / str(i)
                # a 1-D array's shard is the file c/<i> itself (views/n_points), not a folder
                files = [base] if base.is_file() else [f for f in base.rglob("*") if f.is_file()]
                for f in files:
                    to = dst / name / "c" / str(k) / f.relative_to(base)
                    to.parent.mkdir(parents=True, exist_ok=True)
                    os.link(f, to)
            attrs = dict(rec["attributes"], index=k, id=table[k][0])
            records.atomic_write(
                dst / layout.record_key(layout.DONE, k) / "zarr.json",
                records.group_document(attrs),
            )
    return dst


def _drop_spec(path: Path, name: str) -> None:
    from acbins.bins import BinSpec
    from acbins.store.label_writer import delete_labels

    delete_labels(path, BinSpec.parse(name))


def _label_runs(path: Path, engine: str, workers: int | None) -> dict:
    """REPEATS runs, each labelling a resolution the store does not have yet (as a first
    `acbins label` does), then deleting it."""
    from acbins.pipeline.label import run_label

    rates, per_obj, cpu = [], [], []
    for r in range(REPEATS):
        ny = 9 + r + 3 * (workers or 0) + 20 * (engine == "processes")
        os.sync()
        c0 = os.times()
        s = run_label(path, ny, 4, workers=workers, engine=engine)
        c1 = os.times()
        assert s.labelled > 0 and not s.failed, s.as_dict()
        rates.append(s.labels_per_s)
        per_obj.append({k: v / s.labelled * 1e3 for k, v in s.timings.items()})
        cpu.append((c1.user - c0.user + c1.system - c0.system) / s.labelled * 1e3)
        _drop_spec(path, s.spec)
    med = statistics.median(rates)
    k = rates.index(med)
    return {"engine": s.engine, "rate": med, "spread": (min(rates), max(rates)),
            "ms": per_obj[k], "cpu_ms": cpu[k], "labels": s.labels}


def _arithmetic(path: Path) -> list[str]:
    import acbins.store as S
    from acbins import label_kernel as L
    from acbins import se3
    from acbins.bins import BinSpec
    from benchmarks.common import repeat

    g7 = S.open(path).views(0).grasps7
    m = g7.shape[0] * g7.shape[1]
    spec = BinSpec(8, 4)
    fast = repeat(lambda: L.compute_labels(g7, spec), 20)
    exact = repeat(lambda: L.compute_labels_exact(g7, spec), 20)
    ref = repeat(lambda: spec.label_poses(se3.pose_from_7(g7)), 5)
    assert np.array_equal(L.compute_labels(g7, spec), spec.label_poses(se3.pose_from_7(g7)))
    unsure = {}
    for sp in (BinSpec(8, 4), BinSpec(16, 8), BinSpec(255, 255)):
        out = np.empty((min(m, L.BLOCK), 2), np.uint8)
        u = np.empty(len(out), bool)
        L._fast_block(g7.reshape(-1, 7)[: len(out)], sp, out, u)
        unsure[sp.name] = u.mean()
    return [
        f"Arithmetic alone, one object's {m:,} grasps (median of repeats, one thread):",
        "",
        "| path | ms | M labels/s |",
        "|---|---:|---:|",
        f"| `compute_labels` (float32, float64 near edges) | {fast.median * 1e3:.2f} | "
        f"{m / fast.median / 1e6:.0f} |",
        f"| `compute_labels_exact` (float64 in place) | {exact.median * 1e3:.2f} | "
        f"{m / exact.median / 1e6:.0f} |",
        f"| `BinSpec.label_poses(pose_from_7(g))` | {ref.median * 1e3:.2f} | "
        f"{m / ref.median / 1e6:.0f} |",
        "",
        "Grasps relabelled in float64 (within the float32 error budget of an edge): "
        + ", ".join(f"{k} {v:.2%}" for k, v in unsure.items())
        + ".",
        "",
    ]


def _error_budget() -> list[str]:
    """Measured float32 angle errors (the operations of ``_fast_block``) against the budget."""
    from acbins import label_kernel as L
    from acbins import se3
    from acbins.bins import BinSpec

    rng = np.random.default_rng(0)
    q32 = (rng.normal(size=(1_000_000, 4)) * 10.0 ** rng.uniform(-3, 3, (1_000_000, 1))).astype(
        np.float32
    )
    R = se3.matrix_from_quat(q32.astype(np.float64))
    pitch_ref, yaw_ref = BinSpec.angles(R[..., 2])
    w, x, y, z = q32.T
    s = w * w + x * x + y * y + z * z
    ax, ay = 2 * (x * z + w * y), 2 * (y * z - w * x)
    az = (w * w + z * z) - (x * x + y * y)
    rho = np.sqrt(ax * ax + ay * ay)
    pitch = np.arctan2(rho, az).astype(np.float64)
    yaw = np.arctan2(ay, ax)
    yaw = np.where(yaw < 0, yaw + np.float32(2 * math.pi), yaw).astype(np.float64)
    ep = np.abs(pitch - pitch_ref).max()
    ey = np.abs(yaw - yaw_ref)
    ey = np.minimum(ey, 2 * math.pi - ey)
    budget_y = L._C_DIR * s.astype(np.float64) / np.maximum(rho, 1e-30) + L._C_FN
    return [
        "float32 path, 1M random quaternions of norms 1e-3..1e3 against float64 BinSpec: "
        f"pitch error <= {ep:.2g} rad (budget {L._C_DIR + L._C_FN:.2g}, "
        f"{(L._C_DIR + L._C_FN) / ep:.0f}x), yaw error <= {(ey / budget_y).max():.3f} of its "
        f"budget ({1 / (ey / budget_y).max():.0f}x).",
        "",
    ]


def _layouts(rendered: Path, tmp: Path) -> list[str]:
    """Format 1.1 views/grasps (zstd 3 + shuffle, 10 views a chunk) against 1.2's."""
    import zarr
    from zarr.storage import LocalStore

    from acbins.store import layout

    old = layout.data_arrays

    def v11(*a):  # data_arrays(n_objects, n_views, n_grasps, n_points)
        out = old(*a)
        cv = layout.views_per_chunk(a[1])
        return [
            dataclasses.replace(
                s, compressor=layout.COMPRESSOR, chunks=(cv, *s.chunks[1:])
            ) if s.name == "views/grasps" else s
            for s in out
        ]

    rows = []
    n = 10
    for name in ("1.1 (zstd 3 + shuffle, 10 views/chunk)", "1.2 (lz4 + bitshuffle, 1 chunk)"):
        if name.startswith("1.1"):
            layout.data_arrays = v11
        try:
            dst = tmp / f"layout-{name[:3]}.zarr"
            writes = [copy_store(rendered, dst, 1, objects=n) for _ in range(REPEATS)]
        finally:
            layout.data_arrays = old
        w = statistics.median(t for ws in writes for t in ws)
        arr = zarr.open_array(LocalStore(dst, read_only=True), path="views/grasps", mode="r")
        V = arr.shape[0] // n
        reads = []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            for i in range(n):
                arr[i * V : (i + 1) * V]
            reads.append((time.perf_counter() - t0) / n)
        size = sum(f.stat().st_size for f in (dst / "views" / "grasps").rglob("*") if f.is_file())
        rows.append(
            f"| {name} | {w * 1e3:.1f} | {statistics.median(reads) * 1e3:.2f} | "
            f"{size / n / 1e6:.2f} |"
        )
    return [
        f"views/grasps layouts, {n} rendered objects written with `write_object` (the render "
        "stage's write, every array) and read back whole (the labeller's read); medians:",
        "",
        "| views/grasps format | write_object ms/object | read ms/object | MB/object |",
        "|---|---:|---:|---:|",
        *rows,
        "",
    ]


def run() -> list[str]:
    from acbins.pipeline.label import PROCESS_MIN_OBJECTS

    rendered, tiled = rendered_store()
    n_obj = N_RENDERED * TILE
    big = link_store(rendered, rendered.parent / "linked.zarr", LINKS)
    n_big = N_RENDERED * LINKS
    os.sync()
    results = [
        ("20 rendered objects, in this process", _label_runs(rendered, "threads", 1)),
        (f"{n_obj} objects, in this process", _label_runs(tiled, "threads", 1)),
        (f"{n_obj} objects, 2 threads", _label_runs(tiled, "threads", 2)),
        (f"{n_obj} objects, 2 spawned processes", _label_runs(tiled, "processes", 2)),
        (f"{n_big} objects (linked), in this process", _label_runs(big, "threads", 1)),
        (f"{n_big} objects (linked), 2 spawned processes", _label_runs(big, "processes", 2)),
        (f"{n_big} objects (linked), `acbins label` default", _label_runs(big, "auto", None)),
    ]
    lines = [
        "## Label",
        "",
        "`run_label(STORE, ny, 4, workers=W, engine=E)` on a resolution the store does not have "
        f"yet (a first `acbins label`), {REPEATS} runs each, median: labels per second of the "
        "whole run (lock, records, read, compute, write, done-records), per object ms of each "
        "phase (summed over workers) and CPU ms per object of this process (the processes' "
        "own CPU is not in it). V=100 views x G=1000 grasps per object, rendered by "
        f"`acbins render`; the 100-object store is the 20 objects {TILE} times (written); the "
        f"{n_big}-object store links the 20 objects' shard files {LINKS} times (`link_store`). "
        f"`auto` (what `acbins label` runs) picks one thread below {PROCESS_MIN_OBJECTS} "
        "objects, one process per core from there. Reads and writes go through "
        "`acbins.store.shards` (the shard files directly; zarr for other layouts).",
        "",
        "| store, engine | M labels/s | spread | read | compute | write | setup + run | "
        "CPU ms/object |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in results:
        ms = r["ms"]
        lines.append(
            f"| {name} (`{r['engine']}`) | {r['rate'] / 1e6:.1f} | "
            f"{r['spread'][0] / 1e6:.1f}-{r['spread'][1] / 1e6:.1f} | {ms['read']:.2f} | "
            f"{ms['compute']:.2f} | {ms['write']:.2f} | {ms['setup'] + ms['run']:.2f} | "
            f"{r['cpu_ms']:.1f} |"
        )
    lines += [""]
    lines += _arithmetic(rendered)
    lines += _error_budget()
    lines += _layouts(rendered, rendered.parent)
    return lines
