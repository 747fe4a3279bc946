"""Whole-column reads of per-object arrays straight from their shard files.

``objects/*`` is one shard per object (:mod:`acbins.store.layout`), so reading a column through
zarr costs one asynchronous round trip per object: ~0.6 ms, i.e. ~3 s for the five columns of
a 1000-object store (measured here, benchmarks/bench_curate.py), ~27 s for Acronym's 8,872.
:func:`read_column` reads each shard file and decodes it with the codecs zarr itself uses
(:mod:`acbins.store.shards` for numbers; for ``string`` arrays the ``vlen-utf8`` codec's layout,
a little-endian uint32 item count, then per item a uint32 byte length and the UTF-8 bytes),
~20 us an object. Any other layout falls back to zarr.
"""

from __future__ import annotations

import json
from pathlib import Path

import google_crc32c
import numpy as np
import zarr
from zarr.storage import LocalStore

from acbins.store.errors import StoreError
from acbins.store.shards import ShardFile, _blosc, _supported

_EMPTY = 2**64 - 1


def _zarr_column(root: Path, name: str) -> np.ndarray:
    return zarr.open_array(LocalStore(root, read_only=True), path=name, mode="r")[:]


def _strings(root: Path, name: str, meta: dict) -> np.ndarray | None:
    """A 1-D ``string`` array with one item per shard and chunk, read file by file; None when
    its codecs are not ``vlen-utf8`` (+ one ``blosc``) inside ``sharding_indexed``."""
    found = _supported({**meta, "codecs": [_as_bytes(meta["codecs"][0])]})
    shape = meta.get("shape", [])
    if found is None or len(shape) != 1 or found[0] != [1] or found[1] != [1]:
        return None
    inner = meta["codecs"][0]["configuration"]["codecs"]
    if inner[0].get("name") != "vlen-utf8":
        return None
    checksum = found[3]  # format 1.3: each chunk ends in its crc32c, as zarr's codec writes it
    codec = None if found[2] is None else _blosc(found[2], 1)
    fill = str(meta.get("fill_value") or "")
    out = np.empty(shape[0], dtype=object)
    d = root / name / "c"
    for i in range(shape[0]):
        p = d / str(i)
        try:
            data = p.read_bytes()
        except FileNotFoundError:
            out[i] = fill
            continue
        if len(data) < 20:
            raise StoreError(root, f"{p}: shard of {len(data)} bytes has no index")
        raw = data[-20:-4]
        if np.uint32(google_crc32c.value(raw)).tobytes() != data[-4:]:
            raise StoreError(root, f"{p}: shard index checksum does not match")
        off, nb = np.frombuffer(raw, dtype="<u8")
        if off == _EMPTY:
            out[i] = fill
            continue
        if off + nb > len(data) - 20:
            raise StoreError(root, f"{p}: shard index points past the data")
        chunk = data[int(off) : int(off + nb)]
        if checksum:
            chunk, stored = chunk[:-4], chunk[-4:]
            if np.uint32(google_crc32c.value(chunk)).astype("<u4").tobytes() != stored:
                raise StoreError(
                    root, f"{p}: chunk checksum (crc32c) does not match: the file is corrupt"
                )
        if codec is not None:
            chunk = bytes(codec.decode(chunk))
        n = int.from_bytes(chunk[:4], "little")
        ln = int.from_bytes(chunk[4:8], "little")
        if n != 1 or 8 + ln != len(chunk):
            raise StoreError(root, f"{p}: not one vlen-utf8 string")
        out[i] = chunk[8:].decode("utf-8")
    return out


def _as_bytes(sharding: dict) -> dict:
    # _supported checks the sharding codec for a bytes-first inner chain; vlen-utf8 takes the
    # place of bytes for strings, so present it as bytes for that check
    conf = dict(sharding.get("configuration") or {})
    inner = [dict(c) for c in conf.get("codecs") or []]
    if inner and inner[0].get("name") == "vlen-utf8":
        inner[0] = {"name": "bytes", "configuration": {"endian": "little"}}
    return {**sharding, "configuration": {**conf, "codecs": inner}}


def read_column(root: str | Path, name: str) -> np.ndarray:
    """The whole array ``name`` of the store at ``root``: strings as numpy ``StringDType``
    (as zarr returns them), numbers in their dtype; equal to zarr's ``array[:]``."""
    root = Path(root).absolute()
    try:
        meta = json.loads((root / name / "zarr.json").read_bytes())
    except FileNotFoundError:
        raise StoreError(root, f"array {name} is missing") from None
    if meta.get("data_type") == "string":
        got = _strings(root, name, meta) if meta.get("codecs") else None
        if got is None:
            return _zarr_column(root, name)
        return np.array(got.tolist(), dtype=np.dtypes.StringDType())
    sf = ShardFile.open(root, name)
    if sf is None:
        return _zarr_column(root, name)
    n_shards = -(-sf.shape[0] // sf.shard_shape[0])
    rest = (0,) * (len(sf.shape) - 1)
    return np.concatenate([sf.read((i, *rest)) for i in range(n_shards)]) if n_shards else (
        np.zeros(sf.shape, dtype=sf.dtype)
    )
