"""The store's arrays: names, shapes, dtypes, chunks and shards, as functions of O, V, G, N.

Every per-object array (``grasps/*``, ``views/*``, ``labels/*``) has its leading axis
``object`` (one row per object) or ``object_view`` (V rows per object), and its shard holds
exactly one object's rows: one task writes one whole shard, never part of one (zarr 3 loses data
when two writers update parts of the same shard; zarr-python issues 3514 and 3682). Inside a
``views`` shard a chunk holds up to ``VIEWS_PER_CHUNK`` views, so reading one view decodes a
tenth of the shard, not all of it. ``views/grasps`` and ``labels`` shards are one chunk (format
1.2): the labeller and the training reader read and write whole objects, and zarr's per-chunk
overhead was a third of such a read.

``objects/*`` is written once, by the single process that creates the store, before any worker
starts. It too is one shard per object, as DESIGN.md's contract says for every array, so a tool
can treat all arrays alike (the price: 5 small files per object).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from zarr.codecs import BloscCodec, Crc32cCodec

# Measured on V=100, G=1000, N=1024 (2-core VM): one view per chunk writes an object in ~180 ms,
# ten views per chunk in ~60 ms, the whole shard as one chunk also ~60 ms; reading one view costs
# ~5 ms in all three (zarr's per-call overhead dominates), ~9 ms with 20+ views per chunk.
# blosc zstd level 3 + byte shuffle stores 3.6 MB per object instead of 4.1 MB raw (poses and
# padding compress, points and grasps hardly), for ~30 ms more per write; bitshuffle and other
# levels are within a few percent.
COMPRESSOR = BloscCodec(cname="zstd", clevel=3, shuffle="shuffle")
# Format 1.2, measured on rendered objects (V=100, G=1000; benchmarks/bench_label.py): for
# views/grasps (2.8 MB raw per object) lz4 + bitshuffle in one chunk per shard is smaller than
# 1.1's zstd 3 + shuffle in 10-view chunks (2.41 vs 2.50 MB), and faster to write (the render
# stage's write_object: ~63 vs ~80 ms an object) and to read whole (~4.4 vs ~6.3 ms), which
# labelling and the training reader do. For the u1 labels (200 kB per object) it stores 72 kB
# (y8p4; zstd 3: 77 kB) and encodes in 0.1 ms (zstd 3: 2 ms): bitshuffle is what lets lz4 drop
# the unused high bits of small bin numbers.
FAST_COMPRESSOR = BloscCodec(cname="lz4", clevel=5, shuffle="bitshuffle")
# Format 1.3: every inner chunk of every array ends in its crc32c (zarr v3's crc32c codec, last
# in the chain), so a flipped or lost byte in a shard is an error when the chunk is decoded,
# never data. Costs 4 bytes a chunk, and ~0.1 ms to check a 2.8 MB views/grasps chunk.
CHECKSUM = Crc32cCodec()
VIEWS_PER_CHUNK = 10
LABEL_FILL = 255  # an unwritten label is not a bin

OBJECT_ARRAYS = ("objects/id", "objects/category", "objects/mesh_sha256", "objects/split")
OBJECT_SEED = "objects/seed"
SEED_SINCE = (1, 3)  # the format version that added objects/seed
SPLITS = ("train", "test")


@dataclass(frozen=True)
class ArraySpec:
    """One array of the store; its shard holds one object's rows."""

    name: str
    shape: tuple[int, ...]
    dtype: Any
    chunks: tuple[int, ...]
    shards: tuple[int, ...] | None
    fill_value: Any
    dimension_names: tuple[str, ...]
    per: str  # "object" (one row per object) or "view" (V rows per object), or "store"
    compressor: Any = COMPRESSOR

    @property
    def compressors(self) -> tuple[Any, ...]:
        """The bytes-to-bytes codecs of a chunk (format 1.3): the compressor, then crc32c."""
        return (self.compressor, CHECKSUM)

    def rows(self, index: int, n_views: int) -> slice:
        """The leading-axis rows of object ``index``."""
        if self.per == "view":
            return slice(index * n_views, (index + 1) * n_views)
        return slice(index, index + 1)


def views_per_chunk(n_views: int) -> int:
    """Views per chunk: the largest divisor of V not above ``VIEWS_PER_CHUNK`` (a chunk must
    tile its shard exactly)."""
    return max(d for d in range(1, min(VIEWS_PER_CHUNK, n_views) + 1) if n_views % d == 0)


def object_arrays(n_objects: int) -> list[ArraySpec]:
    """``objects/*``: (O,) strings, ``objects/scale`` (O,) f8 and ``objects/seed`` (O,) i8 (the
    object's render seed, :func:`acbins.seeds.object_seed`), one shard per object."""
    c = (1,)
    specs = [
        ArraySpec(n, (n_objects,), str, c, c, "", ("object",), "store") for n in OBJECT_ARRAYS
    ]
    specs.append(ArraySpec("objects/scale", (n_objects,), "f8", c, c, 0.0, ("object",), "store"))
    specs.append(ArraySpec(OBJECT_SEED, (n_objects,), "i8", c, c, -1, ("object",), "store"))
    return specs


def data_arrays(n_objects: int, n_views: int, n_grasps: int, n_points: int) -> list[ArraySpec]:
    """``grasps/*`` and ``views/*``; shards are one object's rows."""
    V, G, N = n_views, n_grasps, n_points
    O = n_objects  # noqa: E741 - DESIGN.md's name
    ov = O * V
    cv = views_per_chunk(V)
    return [
        ArraySpec(
            "grasps/pose",
            (O, G, 4, 4),
            "f4",
            (1, G, 4, 4),
            (1, G, 4, 4),
            0.0,
            ("object", "grasp", "row", "col"),
            "object",
        ),
        ArraySpec(
            "grasps/success", (O, G), "bool", (1, G), (1, G), False, ("object", "grasp"), "object"
        ),
        # Row of each stored grasp in the source file's grasps/transforms (format 1.1). When a
        # file has fewer grasps than G, rows repeat (every source grasp appears once before
        # any appears twice). -1 (the fill): not recorded by the writer.
        ArraySpec(
            "grasps/source_index",
            (O, G),
            "i4",
            (1, G),
            (1, G),
            -1,
            ("object", "grasp"),
            "object",
        ),
        ArraySpec(
            "views/camera_pose",
            (ov, 4, 4),
            "f4",
            (cv, 4, 4),
            (V, 4, 4),
            0.0,
            ("object_view", "row", "col"),
            "view",
        ),
        ArraySpec(
            "views/points",
            (ov, N, 3),
            "f4",
            (cv, N, 3),
            (V, N, 3),
            0.0,
            ("object_view", "point", "xyz"),
            "view",
        ),
        ArraySpec("views/n_points", (ov,), "i4", (V,), (V,), 0, ("object_view",), "view"),
        # one chunk per shard (format 1.2): every reader takes whole objects (labelling, the
        # training reader, validate), and zarr's per-chunk overhead was a third of a read
        ArraySpec(
            "views/grasps",
            (ov, G, 7),
            "f4",
            (V, G, 7),
            (V, G, 7),
            0.0,
            ("object_view", "grasp", "pose7"),
            "view",
            FAST_COMPRESSOR,
        ),
    ]


def label_array(name: str, n_objects: int, n_views: int, n_grasps: int) -> ArraySpec:
    """``labels/{name}``: (O*V, G, 2) u1 ``[c_pitch, c_yaw]``, one object's views per shard,
    one chunk per shard (one read or write per object, no per-chunk overhead; format 1.2)."""
    V, G = n_views, n_grasps
    return ArraySpec(
        f"labels/{name}",
        (n_objects * V, G, 2),
        "u1",
        (V, G, 2),
        (V, G, 2),
        LABEL_FILL,
        ("object_view", "grasp", "pitch_yaw"),
        "view",
        FAST_COMPRESSOR,
    )


def expected_shapes(n_views: int, n_grasps: int, n_points: int) -> dict[str, tuple[int, ...]]:
    """Shape of one object's block of each data array, keyed by array name."""
    V, G, N = n_views, n_grasps, n_points
    return {
        "grasps/pose": (G, 4, 4),
        "grasps/success": (G,),
        "grasps/source_index": (G,),
        "views/camera_pose": (V, 4, 4),
        "views/points": (V, N, 3),
        "views/n_points": (V,),
        "views/grasps": (V, G, 7),
    }


# Paths (relative to the store root) of the per-object records. They are zarr groups whose
# attributes are the record, so the store stays a pure zarr hierarchy (a plain file in it makes
# zarr's member listing warn), and every object has its own key (no shared JSON to race on).
DONE = "done"
FAILURES = "failures"

# The entries an acbins store owns directly under its root: what `--overwrite` may remove
# (acbins.outputs.remove_owned), and nothing else in the folder.
STORE_ENTRIES = ("zarr.json", "objects", "grasps", "views", "labels", DONE, FAILURES)


def record_key(kind: str, index: int, spec: str | None = None) -> str:
    """Group path of object ``index``'s done (``kind="done"``) or failure record."""
    if kind not in (DONE, FAILURES):
        raise ValueError(f"record kind must be {DONE!r} or {FAILURES!r}, got {kind!r}")
    if spec is None:
        return f"{kind}/{index:06d}"
    return f"{kind}/labels/{spec}/{index:06d}"


def record_dir(kind: str, spec: str | None = None) -> str:
    """Group path holding the records of one kind (and label spec)."""
    return kind if spec is None else f"{kind}/labels/{spec}"
