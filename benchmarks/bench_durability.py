"""What the render stage's durability costs (format 1.3): fsyncing an object's shards before its
done-record, listing each shard file's size and crc32c in the record, and a resume's checks of
those records.

    .venv/bin/python benchmarks/bench_durability.py [--objects 20] [--out FILE.md]

Writes ``--objects`` objects of Acronym's size (V=100 views, G=1000 grasps, N=1024 points:
3.6 MB per object) with :func:`acbins.store.write_object` into a store on the disk the
benchmark runs from (``--dir``, default a folder under ``bench-out/``: tmpfs would make fsync
free), once as written now and once with the fsync and the file digests switched off (the
writer before format 1.3), interleaved object by object; then times
:func:`acbins.store.integrity.verify_done` over every record (size checks) and with every record
also checked by crc32c. Prints a Markdown section; medians.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

V, G, N = 100, 1000, 1024


def _object(rng: np.random.Generator) -> dict[str, np.ndarray]:
    from acbins import se3

    pose = np.tile(np.eye(4), (G, 1, 1))
    pose[:, :3, :3] = se3.random_rotations(rng, G)
    pose[:, :3, 3] = rng.uniform(-0.05, 0.05, (G, 3))
    cam = np.tile(np.eye(4), (V, 1, 1))
    cam[:, :3, :3] = se3.random_rotations(rng, V)
    cam[:, :3, 3] = rng.uniform(-0.9, 0.9, (V, 3))
    q = rng.normal(size=(V, G, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q[..., 0] = np.abs(q[..., 0])
    g7 = np.concatenate([rng.uniform(-0.9, 0.9, (V, G, 3)), q], axis=-1)
    return {
        "pose": pose,
        "success": rng.random(G) < 0.5,
        "camera_pose": cam,
        "points": rng.uniform(-0.1, 0.9, (V, N, 3)),
        "n_points": np.full(V, N, dtype=np.int32),
        "grasps7": g7,
        "source_index": np.arange(G),
    }


def shard_crc(directory: Path, reps: int = 200) -> dict[str, tuple[float, float]]:
    """Median ms to read and to write one views/grasps shard (V x G x 7 f4, lz4 + bitshuffle,
    one chunk) through :class:`acbins.store.shards.ShardFile`, with and without the crc32c."""
    import zarr
    from zarr.storage import LocalStore

    from acbins.store import layout
    from acbins.store.shards import ShardFile

    data = np.random.default_rng(0).normal(size=(V, G, 7)).astype("f4")
    buf = np.empty_like(data)
    out = {}
    chains = {"crc32c": [layout.FAST_COMPRESSOR, layout.CHECKSUM], "none": [layout.FAST_COMPRESSOR]}
    for name, comps in chains.items():
        zarr.create_array(LocalStore(directory), name=name, shape=data.shape, dtype="f4",
                          chunks=data.shape, shards=data.shape, compressors=comps)
        sf = ShardFile.open(directory, name)
        sf.write((0, 0, 0), data)
        r, w = [], []
        for _ in range(reps):
            t = time.perf_counter()
            sf.read((0, 0, 0), out=buf)
            r.append(time.perf_counter() - t)
            t = time.perf_counter()
            sf.write((0, 0, 0), data, atomic=False)
            w.append(time.perf_counter() - t)
        out[name] = (1e3 * statistics.median(r), 1e3 * statistics.median(w))
    return out


def run(objects: int = 20, directory: Path = Path("bench-out") / "durability") -> list[str]:
    """The Markdown section (lines) of ``make bench``; see the module docstring."""
    import acbins.store as S
    from acbins.store import integrity, writer

    shutil.rmtree(directory, ignore_errors=True)
    directory.mkdir(parents=True)
    table = [(f"Obj_{i:04d}", "Obj", "0" * 64, "train", 1.0) for i in range(objects)]
    settings = {"views": V, "grasps": G, "points": N}
    kinds = ("durable", "digest", "plain", "nocrc")
    stores = {k: directory / f"{k}.zarr" for k in kinds}
    for k, p in stores.items():
        if k == "nocrc":  # the arrays of format 1.2: no crc32c codec on the chunks
            real = S.layout.ArraySpec.compressors
            S.layout.ArraySpec.compressors = property(lambda s: (s.compressor,))
            S.create_store(p, settings=settings, objects=table)
            S.layout.ArraySpec.compressors = real
        else:
            S.create_store(p, settings=settings, objects=table)
    rng = np.random.default_rng(0)
    data = [_object(rng) for _ in range(min(objects, 4))]
    real_fsync, real_digest = integrity.fsync_paths, integrity.digest_files
    secs: dict[str, list[float]] = {k: [] for k in stores}
    for i in range(objects):
        d = data[i % len(data)]
        for kind, p in stores.items():
            fsync, digest = kind == "durable", kind in ("durable", "digest")
            writer.integrity.fsync_paths = real_fsync if fsync else (lambda paths: None)
            writer.integrity.digest_files = real_digest if digest else (lambda paths: None)
            t0 = time.perf_counter()
            S.write_object(p, i, S.ObjectData(**d))
            secs[kind].append(time.perf_counter() - t0)
    writer.integrity.fsync_paths, writer.integrity.digest_files = real_fsync, real_digest

    done = S.done_indices(stores["durable"])
    t0 = time.perf_counter()
    assert integrity.verify_done(stores["durable"], done) == {}
    shallow = time.perf_counter() - t0
    t0 = time.perf_counter()
    assert integrity.verify_done(stores["durable"], done, newest=len(done)) == {}
    deep = time.perf_counter() - t0

    crc = shard_crc(directory)
    med = {k: 1e3 * statistics.median(v) for k, v in secs.items()}
    lines = [
        "## Durability of the render stage's writes (format 1.3)",
        "",
        f"`.venv/bin/python benchmarks/bench_durability.py --objects {objects}` "
        f"(store on `{directory}`; V={V}, G={G}, N={N}; medians over {objects} objects):",
        "",
        "| write_object | ms/object |",
        "|---|---|",
        f"| format 1.3 as written: crc32c chunks, file digests in the record, shards fsynced "
        f"before it | {med['durable']:.1f} |",
        f"| without the fsync | {med['digest']:.1f} |",
        f"| without the fsync and the file digests | {med['plain']:.1f} |",
        f"| format 1.2's arrays (no crc32c codec), no fsync, no digests | {med['nocrc']:.1f} |",
        "",
        f"Resume checks of {len(done)} done-records: sizes only {1e3 * shallow / len(done):.2f} "
        f"ms/object, sizes and crc32c of every file {1e3 * deep / len(done):.2f} ms/object "
        "(a resume checks crc32c on the newest 16 records only).",
        "",
        f"One views/grasps shard ({V} x {G} x 7 f4, 2.8 MB) through `acbins.store.shards`, "
        "median of 200: read "
        f"{crc['crc32c'][0]:.2f} ms with its crc32c checked vs {crc['none'][0]:.2f} ms "
        f"without; write {crc['crc32c'][1]:.2f} vs {crc['none'][1]:.2f} ms.",
    ]
    shutil.rmtree(directory, ignore_errors=True)
    return [*lines, ""]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", type=int, default=20)
    ap.add_argument("--dir", type=Path, default=Path("bench-out") / "durability")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    text = "\n".join(run(a.objects, a.dir))
    print(text)
    if a.out is not None:
        a.out.write_text(text)


if __name__ == "__main__":
    main()
