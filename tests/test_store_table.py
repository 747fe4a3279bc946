"""acbins.store.table.read_column: whole columns read from the shard files equal zarr's."""

from __future__ import annotations

import numpy as np
import pytest
import zarr
from store_factory import make_store
from zarr.storage import LocalStore

import acbins.store as S
from acbins.store.table import read_column

COLUMNS = ("objects/id", "objects/category", "objects/mesh_sha256", "objects/split",
           "objects/scale", "views/n_points", "grasps/success", "grasps/source_index")


def _zarr(path, name):
    return zarr.open_array(LocalStore(path, read_only=True), path=name, mode="r")[:]


def test_columns_equal_zarrs(tmp_path):
    fs = make_store(tmp_path / "s.zarr", n_objects=4, pending=(2,))  # object 2: only the fill
    for name in COLUMNS:
        got, want = read_column(fs.path, name), _zarr(fs.path, name)
        assert got.dtype == want.dtype and got.shape == want.shape, name
        np.testing.assert_array_equal(got, want, err_msg=name)
    t = S.open(fs.path).objects
    assert t.id.tolist() == [e.id for e in fs.objects]
    np.testing.assert_array_equal(read_column(fs.path, "views/n_points")[:4],
                                  fs.data[0]["n_points"])


def test_unicode_ids_and_a_corrupt_shard(tmp_path):
    p = tmp_path / "u.zarr"
    objs = [("Tasse_é_0.5", "Tässe", "a" * 64, "train", 0.5), ("杯_1", "杯", "b" * 64, "test", 1.0)]
    S.create_store(p, settings={"views": 2, "grasps": 3, "points": 4}, objects=objs)
    assert read_column(p, "objects/id").tolist() == ["Tasse_é_0.5", "杯_1"]
    assert read_column(p, "objects/category").tolist() == _zarr(p, "objects/category").tolist()
    f = p / "objects/id/c/1"
    data = bytearray(f.read_bytes())
    data[-1] ^= 0xFF
    f.write_bytes(bytes(data))
    with pytest.raises(S.StoreError, match="checksum"):
        read_column(p, "objects/id")
