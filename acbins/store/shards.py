"""Whole-shard reads and writes of the store's arrays, without zarr's asynchronous round trip.

Every per-object array has one object per shard (:mod:`acbins.store.layout`), and the labeller
and the training reader move whole objects. Through zarr-python 3 each such read or write is a
hop to its event-loop thread plus a thread-pool hop per codec; for a ``views/grasps`` shard
(2.8 MB raw, one chunk) that machinery took ~2 of the ~3 ms a read cost, and ~2 of the ~2.3 ms
a labels write cost (benchmarks/bench_label.py). :class:`ShardFile` reads and writes the shard
file itself, with the codecs zarr itself uses (numcodecs' Blosc, google_crc32c), following the
zarr v3 ``sharding_indexed`` specification: inner chunks encoded one after another (from format 1.3
each ending in the crc32c of its encoded bytes, little-endian, as zarr's ``crc32c`` codec
writes it; a mismatch raises :class:`StoreError` naming the file), then an index of
``(offset, nbytes)`` uint64 pairs per inner chunk in C order (``2**64 - 1`` twice for an empty
chunk), little-endian, followed by its crc32c.

Only the codec chains acbins writes are handled (checked against the array's ``zarr.json``): a
sharding codec over ``bytes`` (little-endian) and at most one ``blosc``, its index ``bytes`` +
``crc32c`` at the end, an optional ``crc32c`` last in the inner chain, the default chunk key
encoding. :meth:`ShardFile.open` returns ``None``
for anything else, and callers fall back to zarr, so a store written by other tools still reads.
Tests check both directions against zarr: what this writes zarr reads back equal, and what zarr
writes this reads back equal.
"""

from __future__ import annotations

import json
import math
import os
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import google_crc32c
import numpy as np
from numcodecs import Blosc

from acbins.store.errors import StoreError

_EMPTY = np.uint64(2**64 - 1)
_SHUFFLE = {"noshuffle": 0, "shuffle": 1, "bitshuffle": 2}


def _blosc(config: dict[str, Any], itemsize: int) -> Blosc:
    # as zarr's BloscCodec builds it (numcodecs >= 0.16 takes the typesize)
    return Blosc.from_config(
        {
            "cname": config["cname"],
            "clevel": int(config["clevel"]),
            "shuffle": _SHUFFLE[config["shuffle"]],
            "blocksize": int(config.get("blocksize", 0)),
            "typesize": int(config.get("typesize") or itemsize),
        }
    )


def _supported(
    meta: dict[str, Any],
) -> tuple[list[int], list[int], dict | None, bool] | None:
    """(shard shape, inner chunk shape, blosc configuration or None, whether each chunk ends in
    a crc32c) of an array's metadata when its codec chain is one this module reads and writes,
    else None."""
    enc = meta.get("chunk_key_encoding") or {}
    if (
        enc.get("name") != "default"
        or (enc.get("configuration") or {}).get("separator", "/") != "/"
    ):
        return None
    if meta.get("storage_transformers") or meta.get("chunk_grid", {}).get("name") != "regular":
        return None
    codecs = meta.get("codecs") or []
    if len(codecs) != 1 or codecs[0].get("name") != "sharding_indexed":
        return None
    conf = codecs[0].get("configuration") or {}
    if conf.get("index_location", "end") != "end":
        return None
    index_codecs = [c.get("name") for c in conf.get("index_codecs") or []]
    if index_codecs != ["bytes", "crc32c"]:
        return None
    if (conf["index_codecs"][0].get("configuration") or {}).get("endian", "little") != "little":
        return None
    inner = conf.get("codecs") or []
    if not inner or inner[0].get("name") != "bytes":
        return None
    if (inner[0].get("configuration") or {}).get("endian", "little") != "little":
        return None
    crc = inner[-1].get("name") == "crc32c"  # format 1.3: a checksum ends every chunk
    rest = inner[1:-1] if crc else inner[1:]
    blosc = None
    if len(rest) == 1 and rest[0].get("name") == "blosc":
        blosc = dict(rest[0].get("configuration") or {})
        if blosc.get("shuffle") not in _SHUFFLE:
            return None
    elif rest:
        return None
    shard = [int(x) for x in meta["chunk_grid"]["configuration"]["chunk_shape"]]
    chunk = [int(x) for x in conf["chunk_shape"]]
    if len(shard) != len(chunk) or any(s % c for s, c in zip(shard, chunk, strict=True)):
        return None
    return shard, chunk, blosc, crc


@dataclass(frozen=True)
class ShardFile:
    """Direct access to the shards of one sharded array of a store (see the module docstring).
    ``read`` and ``write`` take the shard's grid coordinates (``(object, 0, ...)`` for
    acbins' per-object arrays)."""

    root: Path
    name: str
    shape: tuple[int, ...]
    dtype: np.dtype
    shard_shape: tuple[int, ...]
    chunk_shape: tuple[int, ...]
    fill_value: Any
    codec: Blosc | None
    checksum: bool = False  # each inner chunk ends in its crc32c (format 1.3)

    @classmethod
    def open(cls, root: str | Path, name: str) -> ShardFile | None:
        """The array ``name`` of the store at ``root``, or None when its layout is not one this
        module handles (use zarr then). Raises :class:`StoreError` when the array is missing."""
        root = Path(root).absolute()
        meta_path = root / name / "zarr.json"
        try:
            meta = json.loads(meta_path.read_bytes())
        except FileNotFoundError:
            raise StoreError(root, f"array {name} is missing") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise StoreError(root, f"{name}/zarr.json is not valid JSON: {e}") from None
        if meta.get("node_type") != "array" or meta.get("zarr_format") != 3:
            raise StoreError(root, f"{name} is not a zarr v3 array")
        found = _supported(meta)
        try:
            dtype = np.dtype(meta["data_type"]).newbyteorder("<")
        except TypeError:
            return None  # strings and other zarr-only data types
        if found is None or dtype.kind not in "biuf":
            return None
        shard, chunk, blosc, crc = found
        fill = meta.get("fill_value", 0)
        return cls(
            root=root,
            name=name,
            shape=tuple(int(x) for x in meta["shape"]),
            dtype=dtype,
            shard_shape=tuple(shard),
            chunk_shape=tuple(chunk),
            fill_value=fill,
            codec=None if blosc is None else _blosc(blosc, dtype.itemsize),
            checksum=crc,
        )

    @property
    def chunks_per_shard(self) -> tuple[int, ...]:
        return tuple(s // c for s, c in zip(self.shard_shape, self.chunk_shape, strict=True))

    def path(self, shard: tuple[int, ...]) -> Path:
        """The file of shard ``shard`` (grid coordinates)."""
        return self.root / self.name / "c" / "/".join(str(int(i)) for i in shard)

    def _check(self, shard: tuple[int, ...]) -> tuple[int, ...]:
        shard = tuple(int(i) for i in shard)
        grid = [math.ceil(n / s) for n, s in zip(self.shape, self.shard_shape, strict=True)]
        if len(shard) != len(grid) or not all(0 <= i < g for i, g in zip(shard, grid, strict=True)):
            raise StoreError(self.root, f"{self.name}: shard {shard} outside the grid {grid}")
        return shard

    def _region(self, shard: tuple[int, ...]) -> tuple[int, ...]:
        # the part of the shard inside the array (zarr stores edge chunks at full size)
        return tuple(
            min(s, n - i * s) for i, s, n in zip(shard, self.shard_shape, self.shape, strict=True)
        )

    def read(self, shard: tuple[int, ...], out: np.ndarray | None = None) -> np.ndarray:
        """The whole shard as an array of the shard's shape (clipped at the array's edge); the
        fill value where nothing was written. ``out``: a C-contiguous array of that shape and
        dtype to decode into. Raises :class:`StoreError` for a corrupt shard."""
        shard = self._check(shard)
        region = self._region(shard)
        if out is None:
            out = np.empty(region, dtype=self.dtype)
        elif out.shape != region or out.dtype != self.dtype or not out.flags.c_contiguous:
            raise ValueError(f"out must be C-contiguous {self.dtype} of shape {region}")
        p = self.path(shard)
        try:
            data = p.read_bytes()
        except FileNotFoundError:
            out[...] = self.fill_value
            return out
        offsets = self._index(data, p)
        cps = self.chunks_per_shard
        if len(cps) and cps == (1,) * len(cps) and region == self.shard_shape:
            self._decode(data, offsets[0], out, p)  # the common case: straight into out
            return out
        buf = np.empty(self.chunk_shape, dtype=self.dtype)
        for k, pos in enumerate(np.ndindex(*cps)):
            lo = [i * c for i, c in zip(pos, self.chunk_shape, strict=True)]
            if any(a >= r for a, r in zip(lo, region, strict=True)):
                continue
            sel = tuple(
                slice(a, min(a + c, r))
                for a, c, r in zip(lo, self.chunk_shape, region, strict=True)
            )
            if offsets[k][0] == _EMPTY:
                out[sel] = self.fill_value
                continue
            self._decode(data, offsets[k], buf, p)
            out[sel] = buf[tuple(slice(0, s.stop - s.start) for s in sel)]
        return out

    def _index(self, data: bytes, p: Path) -> np.ndarray:
        n = int(np.prod(self.chunks_per_shard))
        size = 16 * n + 4
        if len(data) < size:
            raise StoreError(self.root, f"{p}: shard of {len(data)} bytes has no index")
        raw = memoryview(data)[len(data) - size : len(data) - 4]
        crc = np.uint32(google_crc32c.value(raw)).tobytes()
        if crc != data[-4:]:
            raise StoreError(
                self.root, f"{p}: shard index checksum does not match (truncated or corrupt)"
            )
        index = np.frombuffer(raw, dtype="<u8").reshape(n, 2)
        for off, nb in index:
            if off != _EMPTY and off + nb > len(data) - size:
                raise StoreError(self.root, f"{p}: shard index points past the data")
        return index

    def _decode(self, data: bytes, entry: np.ndarray, dest: np.ndarray, p: Path) -> None:
        off, nb = int(entry[0]), int(entry[1])
        chunk = memoryview(data)[off : off + nb]
        if self.checksum:  # as zarr's crc32c codec: the last 4 bytes, little-endian
            if nb < 4:
                raise StoreError(self.root, f"{p}: a chunk of {nb} bytes has no checksum")
            chunk, stored = chunk[:-4], bytes(chunk[-4:])
            if np.uint32(google_crc32c.value(chunk)).astype("<u4").tobytes() != stored:
                raise StoreError(
                    self.root,
                    f"{p}: chunk checksum (crc32c) does not match: the file is corrupt",
                )
            nb -= 4
        try:
            if self.codec is None:
                if nb != dest.nbytes:
                    raise ValueError(f"{nb} bytes for a chunk of {dest.nbytes}")
                np.copyto(dest, np.frombuffer(chunk, dtype=self.dtype).reshape(dest.shape))
            else:
                self.codec.decode(chunk, out=dest)
        except (RuntimeError, ValueError) as e:
            raise StoreError(self.root, f"{p}: cannot decode a chunk ({e})") from None

    def encode(self, data: np.ndarray) -> bytes:
        """The bytes of a shard holding ``data`` (the shard's shape: whole shards only)."""
        a = np.ascontiguousarray(data, dtype=self.dtype)
        if a.shape != self.shard_shape:
            raise ValueError(f"{self.name}: a shard is {self.shard_shape}, got {a.shape}")
        parts: list[bytes] = []
        index = np.empty((int(np.prod(self.chunks_per_shard)), 2), dtype="<u8")
        offset = 0
        for k, pos in enumerate(np.ndindex(*self.chunks_per_shard)):
            sel = tuple(
                slice(i * c, (i + 1) * c) for i, c in zip(pos, self.chunk_shape, strict=True)
            )
            chunk = np.ascontiguousarray(a[sel])
            enc = chunk.tobytes() if self.codec is None else bytes(self.codec.encode(chunk))
            if self.checksum:
                enc += np.uint32(google_crc32c.value(enc)).astype("<u4").tobytes()
            parts.append(enc)
            index[k] = (offset, len(enc))
            offset += len(enc)
        raw = index.tobytes()
        parts.append(raw)
        parts.append(np.uint32(google_crc32c.value(raw)).tobytes())
        return b"".join(parts)

    def write(self, shard: tuple[int, ...], data: np.ndarray, *, atomic: bool = True) -> None:
        """Write the whole shard ``shard`` holding ``data``. ``atomic``: through a temporary
        file renamed over the shard, so a crash leaves the old shard or the new one, never part
        of one; writers whose done-record, written after the shard, is the commit (the label
        writer) may pass ``atomic=False``, as zarr itself writes (~0.3 ms less per shard)."""
        shard = self._check(shard)
        if self._region(shard) != self.shard_shape:
            raise ValueError(f"{self.name}: shard {shard} is an edge shard; write it with zarr")
        blob = self.encode(data)
        p = self.path(shard)
        p.parent.mkdir(parents=True, exist_ok=True)
        if not atomic:
            p.write_bytes(blob)
            return
        tmp = p.with_name(f".{p.name}.{uuid.uuid4().hex}.tmp")
        try:
            tmp.write_bytes(blob)
            os.replace(tmp, p)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise


__all__ = ["ShardFile"]
