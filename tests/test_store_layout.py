"""Array layout: shapes, and every object exactly one shard of every per-object array."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acbins.bins import BinSpec
from acbins.store import create_labels, create_store, layout


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 500))
def test_views_per_chunk_tiles_the_shard(v):
    c = layout.views_per_chunk(v)
    assert 1 <= c <= layout.VIEWS_PER_CHUNK
    assert v % c == 0


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 20), st.integers(1, 30), st.integers(1, 50), st.integers(1, 64))
def test_data_array_shapes_and_shards(o, v, g, n):
    specs = {s.name: s for s in layout.data_arrays(o, v, g, n)}
    block = layout.expected_shapes(v, g, n)
    assert set(specs) == set(block)
    for name, s in specs.items():
        # One object's block is exactly one shard.
        shard = block[name] if s.per == "view" else (1, *block[name])
        assert s.shards == shard
        assert s.shape == (o * shard[0], *shard[1:])
        assert all(sh % ch == 0 for sh, ch in zip(s.shards, s.chunks, strict=True))


def test_rows_of_an_object():
    pts = next(s for s in layout.data_arrays(3, 4, 5, 16) if s.name == "views/points")
    pose = next(s for s in layout.data_arrays(3, 4, 5, 16) if s.name == "grasps/pose")
    assert pts.rows(2, 4) == slice(8, 12)
    assert pose.rows(2, 4) == slice(2, 3)


def test_record_keys():
    assert layout.record_key("done", 7) == "done/000007"
    assert layout.record_key("failures", 7, "y8p4") == "failures/labels/y8p4/000007"
    with pytest.raises(ValueError, match="record kind"):
        layout.record_key("other", 1)


def _meta(store, name):
    return json.loads((store / name / "zarr.json").read_text())


def test_every_object_is_one_shard_in_the_metadata(tmp_path):
    o, v, g, n = 3, 4, 5, 16
    p = tmp_path / "s.zarr"
    objs = [(f"o{i}", "c", "0" * 64, "train", 1.0) for i in range(o)]
    create_store(p, settings={"views": v, "grasps": g, "points": n}, objects=objs)
    create_labels(p, BinSpec(8, 4))
    per_object = {
        "grasps/pose": (1, g, 4, 4),
        "grasps/success": (1, g),
        "views/camera_pose": (v, 4, 4),
        "views/points": (v, n, 3),
        "views/n_points": (v,),
        "views/grasps": (v, g, 7),
        "labels/y8p4": (v, g, 2),
        "objects/id": (1,),
        "objects/category": (1,),
        "objects/mesh_sha256": (1,),
        "objects/split": (1,),
        "objects/scale": (1,),
    }
    for name, shard in per_object.items():
        m = _meta(p, name)
        (codec,) = m["codecs"]
        assert codec["name"] == "sharding_indexed", name
        assert tuple(m["chunk_grid"]["configuration"]["chunk_shape"]) == shard, name
        rows = shard[0]
        assert m["shape"][0] == o * rows, name
        inner = codec["configuration"]["chunk_shape"]
        assert all(s % c == 0 for s, c in zip(shard, inner, strict=True)), name
    dtypes = {name: _meta(p, name)["data_type"] for name in per_object if "objects/" not in name}
    assert dtypes == {
        "grasps/pose": "float32",
        "grasps/success": "bool",
        "views/camera_pose": "float32",
        "views/points": "float32",
        "views/n_points": "int32",
        "views/grasps": "float32",
        "labels/y8p4": "uint8",
    }
    for name in layout.OBJECT_ARRAYS:
        assert _meta(p, name)["data_type"] == "string"
    assert _meta(p, "objects/scale")["data_type"] == "float64"
