"""The store's arrays: names, shapes, dtypes, chunks and shards, as functions of O, V, G, N.

Every per-object array (``grasps/*``, ``views/*``, ``labels/*``) has its leading axis
``object`` (one row per object) or ``object_view`` (V rows per object), and its shard holds
exactly one object's rows: one task writes one whole shard, never part of one (zarr 3 loses data
when two writers update parts of the same shard; zarr-python issues 3514 and 3682). Inside a
``views``/``labels`` shard each view is its own chunk, so a data loader reading one view reads
only that chunk and the shard index.

``objects/*`` is written once, by the single process that creates the store, before any worker
starts; it is one chunk per array (one shard file per object would mean 5 x O tiny files for
metadata nobody writes concurrently).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from zarr.codecs import BloscCodec

# Measured (see tests/test_store_layout.py and the report): zstd level 3 with byte shuffle gives
# the best size/speed trade-off on float32 poses and points among blosc's zstd/lz4 settings.
COMPRESSOR = BloscCodec(cname="zstd", clevel=3, shuffle="shuffle")
VIEWS_PER_CHUNK = 1
LABEL_FILL = 255  # an unwritten label is not a bin

OBJECT_ARRAYS = ("objects/id", "objects/category", "objects/mesh_sha256", "objects/split")
SPLITS = ("train", "test")


@dataclass(frozen=True)
class ArraySpec:
    """One array of the store. ``shards`` is None for arrays written only at creation."""

    name: str
    shape: tuple[int, ...]
    dtype: Any
    chunks: tuple[int, ...]
    shards: tuple[int, ...] | None
    fill_value: Any
    dimension_names: tuple[str, ...]
    per: str  # "object" (one row per object) or "view" (V rows per object), or "store"

    def rows(self, index: int, n_views: int) -> slice:
        """The leading-axis rows of object ``index``."""
        if self.per == "view":
            return slice(index * n_views, (index + 1) * n_views)
        return slice(index, index + 1)


def _v(n_views: int) -> int:
    return min(VIEWS_PER_CHUNK, n_views)


def object_arrays(n_objects: int) -> list[ArraySpec]:
    """``objects/*``: (O,) strings and ``objects/scale`` (O,) f8, one chunk each."""
    c = (max(n_objects, 1),)
    specs = [ArraySpec(n, (n_objects,), str, c, None, "", ("object",), "store") for n in OBJECT_ARRAYS]
    specs.append(
        ArraySpec("objects/scale", (n_objects,), "f8", c, None, 0.0, ("object",), "store")
    )
    return specs


def data_arrays(n_objects: int, n_views: int, n_grasps: int, n_points: int) -> list[ArraySpec]:
    """``grasps/*`` and ``views/*``; shards are one object's rows."""
    O, V, G, N = n_objects, n_views, n_grasps, n_points
    ov = O * V
    cv = _v(V)
    return [
        ArraySpec(
            "grasps/pose", (O, G, 4, 4), "f4", (1, G, 4, 4), (1, G, 4, 4), 0.0,
            ("object", "grasp", "row", "col"), "object",
        ),
        ArraySpec("grasps/success", (O, G), "bool", (1, G), (1, G), False, ("object", "grasp"),
                  "object"),
        ArraySpec(
            "views/camera_pose", (ov, 4, 4), "f4", (cv, 4, 4), (V, 4, 4), 0.0,
            ("object_view", "row", "col"), "view",
        ),
        ArraySpec(
            "views/points", (ov, N, 3), "f4", (cv, N, 3), (V, N, 3), 0.0,
            ("object_view", "point", "xyz"), "view",
        ),
        ArraySpec("views/n_points", (ov,), "i4", (V,), (V,), 0, ("object_view",), "view"),
        ArraySpec(
            "views/grasps", (ov, G, 7), "f4", (cv, G, 7), (V, G, 7), 0.0,
            ("object_view", "grasp", "pose7"), "view",
        ),
    ]


def label_array(name: str, n_objects: int, n_views: int, n_grasps: int) -> ArraySpec:
    """``labels/{name}``: (O*V, G, 2) u1 ``[c_pitch, c_yaw]``, one object's views per shard."""
    V, G = n_views, n_grasps
    return ArraySpec(
        f"labels/{name}", (n_objects * V, G, 2), "u1", (_v(V), G, 2), (V, G, 2), LABEL_FILL,
        ("object_view", "grasp", "pitch_yaw"), "view",
    )


def expected_shapes(n_views: int, n_grasps: int, n_points: int) -> dict[str, tuple[int, ...]]:
    """Shape of one object's block of each data array, keyed by array name."""
    V, G, N = n_views, n_grasps, n_points
    return {
        "grasps/pose": (G, 4, 4),
        "grasps/success": (G,),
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
