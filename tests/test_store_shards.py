"""acbins.store.shards: whole-shard reads and writes agree with zarr in both directions."""

from __future__ import annotations

import numpy as np
import pytest
import zarr
from zarr.codecs import BloscCodec
from zarr.storage import LocalStore

from acbins.store import layout
from acbins.store.errors import StoreError
from acbins.store.shards import ShardFile


def _zarr_array(root, name, shape, dtype, chunks, shards, fill, compressor):
    return zarr.create_array(
        LocalStore(root),
        name=name,
        shape=shape,
        dtype=dtype,
        chunks=chunks,
        shards=shards,
        fill_value=fill,
        compressors=(
            None if compressor is None
            else list(compressor) if isinstance(compressor, tuple) else [compressor]
        ),
    )


CASES = [
    # name, shape, dtype, chunks (inner), shards, fill, compressor
    ("labels", (6, 5, 2), "u1", (3, 5, 2), (3, 5, 2), 255, layout.FAST_COMPRESSOR),
    ("grasps7", (4, 3, 7), "f4", (2, 3, 7), (2, 3, 7), 0.0, layout.FAST_COMPRESSOR),
    ("points", (8, 6, 3), "f4", (2, 6, 3), (4, 6, 3), 0.0, layout.COMPRESSOR),
    ("success", (3, 9), "bool", (1, 9), (1, 9), False, layout.COMPRESSOR),
    ("index", (3, 9), "i4", (1, 3), (1, 9), -1, None),
    ("zstd", (4, 4, 4), "f8", (1, 2, 4), (2, 4, 4), 0.0, BloscCodec(cname="zstd", clevel=1)),
    # format 1.3: the compressor, then a crc32c on every inner chunk
    ("labels-crc", (6, 5, 2), "u1", (3, 5, 2), (3, 5, 2), 255,
     (layout.FAST_COMPRESSOR, layout.CHECKSUM)),
    ("points-crc", (8, 6, 3), "f4", (2, 6, 3), (4, 6, 3), 0.0,
     (layout.COMPRESSOR, layout.CHECKSUM)),
    ("index-crc", (3, 9), "i4", (1, 3), (1, 9), -1, (layout.CHECKSUM,)),
]
CRC_CASES = [c for c in CASES if c[0].endswith("-crc")]


def _data(shape, dtype, rng):
    if np.dtype(dtype) == bool:
        return rng.random(shape) < 0.5
    if np.dtype(dtype).kind in "iu":
        return rng.integers(0, 200, shape).astype(dtype)
    return rng.normal(size=shape).astype(dtype)


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_reads_what_zarr_wrote(tmp_path, case):
    name, shape, dtype, chunks, shards, fill, comp = case
    arr = _zarr_array(tmp_path, name, shape, dtype, chunks, shards, fill, comp)
    data = _data(shape, dtype, np.random.default_rng(0))
    arr[: shards[0]] = data[: shards[0]]  # shard 0 only; shard 1 is never written
    sf = ShardFile.open(tmp_path, name)
    assert sf is not None
    rest = (0,) * (len(shape) - 1)
    np.testing.assert_array_equal(sf.read((0, *rest)), data[: shards[0]])
    missing = sf.read((1, *rest))
    np.testing.assert_array_equal(missing, np.full(missing.shape, fill, dtype=dtype))


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_zarr_reads_what_it_wrote(tmp_path, case):
    name, shape, dtype, chunks, shards, fill, comp = case
    _zarr_array(tmp_path, name, shape, dtype, chunks, shards, fill, comp)
    sf = ShardFile.open(tmp_path, name)
    data = _data(shape, dtype, np.random.default_rng(1))
    rest = (0,) * (len(shape) - 1)
    for k in range(shape[0] // shards[0]):
        sf.write((k, *rest), data[k * shards[0] : (k + 1) * shards[0]])
    got = zarr.open_array(LocalStore(tmp_path, read_only=True), path=name, mode="r")[:]
    np.testing.assert_array_equal(got, data)
    assert not list((tmp_path / name).rglob("*.tmp")), "temporary files left behind"


@pytest.mark.parametrize("case", [CASES[0], *CRC_CASES], ids=lambda c: c[0])
def test_written_bytes_equal_zarrs(tmp_path, case):
    # same codecs, same parameters: the shard file is the one zarr writes
    name, shape, dtype, chunks, shards, fill, comp = case
    a = _zarr_array(tmp_path / "a", name, shape, dtype, chunks, shards, fill, comp)
    _zarr_array(tmp_path / "b", name, shape, dtype, chunks, shards, fill, comp)
    data = _data(shape, dtype, np.random.default_rng(2))
    n = shards[0]
    a.with_config({"write_empty_chunks": True})[:n] = data[:n]
    sf = ShardFile.open(tmp_path / "b", name)
    assert sf.checksum == name.endswith("-crc")
    sf.write((0,) * len(shape), data[:n])
    key = "c/" + "/".join("0" * len(shape))
    assert (tmp_path / "a" / name / key).read_bytes() == (tmp_path / "b" / name / key).read_bytes()


def test_empty_inner_chunks_read_as_fill(tmp_path):
    # zarr leaves an all-fill inner chunk out of the shard (index entry 2**64-1)
    arr = _zarr_array(tmp_path, "p", (4, 3), "f4", (1, 3), (4, 3), 7.0, layout.COMPRESSOR)
    data = np.arange(12, dtype="f4").reshape(4, 3)
    data[2] = 7.0
    arr[:] = data
    np.testing.assert_array_equal(ShardFile.open(tmp_path, "p").read((0, 0)), data)


def test_edge_shard_is_clipped(tmp_path):
    arr = _zarr_array(tmp_path, "e", (5, 2), "i4", (2, 2), (2, 2), 0, layout.COMPRESSOR)
    data = np.arange(10, dtype="i4").reshape(5, 2)
    arr[:] = data
    sf = ShardFile.open(tmp_path, "e")
    np.testing.assert_array_equal(sf.read((2, 0)), data[4:])
    with pytest.raises(ValueError, match="edge shard"):
        sf.write((2, 0), np.zeros((2, 2), "i4"))


def test_read_into_out(tmp_path):
    name, shape, dtype, chunks, shards, fill, comp = CASES[1]
    arr = _zarr_array(tmp_path, name, shape, dtype, chunks, shards, fill, comp)
    data = _data(shape, dtype, np.random.default_rng(3))
    arr[:] = data
    sf = ShardFile.open(tmp_path, name)
    out = np.empty(shards, dtype=dtype)
    assert sf.read((1, 0, 0), out=out) is out
    np.testing.assert_array_equal(out, data[2:])
    with pytest.raises(ValueError, match="C-contiguous"):
        sf.read((1, 0, 0), out=np.empty(shards, dtype="f8"))


def test_corrupt_shards_are_errors_naming_the_file(tmp_path):
    name, shape, dtype, chunks, shards, fill, comp = CASES[1]
    arr = _zarr_array(tmp_path, name, shape, dtype, chunks, shards, fill, comp)
    arr[:] = _data(shape, dtype, np.random.default_rng(4))
    sf = ShardFile.open(tmp_path, name)
    p = sf.path((0, 0, 0))
    blob = bytearray(p.read_bytes())
    blob[-1] ^= 0xFF
    p.write_bytes(bytes(blob))
    with pytest.raises(StoreError, match="checksum") as e:
        sf.read((0, 0, 0))
    assert str(p) in str(e.value)
    p.write_bytes(b"abc")
    with pytest.raises(StoreError, match="no index"):
        sf.read((0, 0, 0))
    with pytest.raises(StoreError, match="outside the grid"):
        sf.read((5, 0, 0))


def test_unhandled_layouts_fall_back(tmp_path):
    # no sharding, or strings: None (callers use zarr)
    zarr.create_array(LocalStore(tmp_path), name="plain", shape=(4,), dtype="f4", chunks=(2,))
    assert ShardFile.open(tmp_path, "plain") is None
    zarr.create_array(
        LocalStore(tmp_path), name="s", shape=(2,), dtype=str, chunks=(1,), shards=(1,)
    )
    assert ShardFile.open(tmp_path, "s") is None
    with pytest.raises(StoreError, match="missing"):
        ShardFile.open(tmp_path, "nothing")
