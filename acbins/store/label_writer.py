"""Writing labels: create a resolution's ``labels/y{ny}p{np}`` array, write whole objects'
labels and their label done-records, delete a resolution.

The labeller (:mod:`acbins.pipeline.label`) computes the labels; this module only stores them,
one object a shard, as :mod:`acbins.store.writer` stores the data they are computed from.
"""

from __future__ import annotations

import os
import shutil
import socket
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import zarr

import acbins
from acbins.bins import BinSpec
from acbins.store import integrity, layout, records
from acbins.store.errors import StoreError, StoreMismatch
from acbins.store.reader import load_attrs
from acbins.store.schema import DoneRecord, LabelSpec
from acbins.store.shards import ShardFile
from acbins.store.writer import (
    _check_index,
    _now,
    _object_id,
    _open_array,
    _zstore,
    create_array,
    first_difference,
)

# Label attributes older acbins wrote beside the spec's own fields, which hold the same facts.
_IMPLIED_ATTRS = ("bins", "conventions")


def create_labels(path: str | Path, bins: BinSpec, attrs: dict[str, Any] | None = None) -> None:
    """Create the ``labels/{bins.name}`` array (O*V, G, 2) u1 and its record groups.

    ``attrs`` (JSON-serialisable) are kept in the array's attributes with the spec
    (:class:`LabelSpec`). If the array exists with the same spec and attrs this is a no-op
    (resume); otherwise :class:`StoreMismatch`. Call it from one process, before the workers.
    """
    path = Path(path).absolute()
    root_attrs = load_attrs(path)
    spec = LabelSpec.of(bins, attrs)
    spec_name = bins.name
    c = root_attrs.counts
    aspec = layout.label_array(spec_name, c.objects, c.views, c.grasps)
    want = spec.model_dump(mode="json")
    try:
        existing = zarr.open_array(_zstore(path, True), path=aspec.name, mode="r")
    except FileNotFoundError:
        existing = None
    if existing is not None:
        have = dict(existing.attrs)
        if isinstance(have.get("attrs"), dict):
            # acbins < 0.2 also wrote the resolution and conventions into attrs: the spec's own
            # fields hold them, so a resumed labelling of such a store compares those
            have["attrs"] = {k: v for k, v in have["attrs"].items() if k not in _IMPLIED_ATTRS}
        d = first_difference(have, want, f"labels.{spec_name}")
        if d is not None:
            raise StoreMismatch(path, *d)
        if existing.shape != aspec.shape:
            raise StoreMismatch(path, f"labels.{spec_name}.shape", existing.shape, aspec.shape)
    else:
        arr = create_array(zarr.open_group(_zstore(path), mode="r+"), aspec)
        arr.attrs.update(want)
    for kind in (layout.DONE, layout.FAILURES):
        records.ensure_group(path, layout.record_dir(kind, spec_name))


class LabelWriter:
    """Writes whole objects' labels of one spec: the store's attributes, the label array and the
    object ids are read once, not per object (they cost more than the labels themselves).

    ``ids``: ``objects/id`` in store order, if the caller has them (else each object's id is
    read when its record is written). One writer may be shared by threads: each call writes
    its own object's shard and record.
    """

    def __init__(
        self, path: str | Path, bins: BinSpec, *, ids: Sequence[str] | None = None
    ) -> None:
        self.path = Path(path).absolute()
        self.attrs = load_attrs(self.path)
        spec_name = bins.name
        records.require_label_spec(self.path, spec_name)
        self.spec_name = spec_name
        self.n_yaw, self.n_pitch = bins.ny, bins.np
        c = self.attrs.counts
        self.aspec = layout.label_array(spec_name, c.objects, c.views, c.grasps)
        # write_empty_chunks: skip zarr's check of every shard for "all fill" (labels never are;
        # numpy's array_equal with equal_nan costs ~0.6 ms an object)
        self.array = _open_array(self.path, self.aspec.name).with_config(
            {"write_empty_chunks": True}
        )
        # one object's labels are one shard: written as a file directly when the layout allows
        # (2-3x faster than through zarr: acbins.store.shards), else through zarr
        self.shards = ShardFile.open(self.path, self.aspec.name)
        if self.shards is not None and self.shards.shard_shape != (c.views, c.grasps, 2):
            self.shards = None
        self.ids = None if ids is None else [str(x) for x in ids]

    def write(self, index: int, labels: np.ndarray) -> DoneRecord:
        """Write object ``index``'s labels ``(V, G, 2)`` ``[c_pitch, c_yaw]`` (camera-frame
        approach bins), then its label done-record (removing a failure record)."""
        path, c, name = self.path, self.attrs.counts, self.spec_name
        i = _check_index(path, self.attrs, index)
        a = np.asarray(labels)
        if a.shape != (c.views, c.grasps, 2):
            raise StoreError(
                path, f"labels {name}: expected shape {(c.views, c.grasps, 2)}, got {a.shape}"
            )
        if a.dtype.kind not in "iu":
            raise StoreError(path, f"labels {name}: expected integers, got {a.dtype}")
        ny, np_ = self.n_yaw, self.n_pitch
        if a.size and (
            (a.dtype.kind == "i" and a.min() < 0) or a[..., 0].max() >= np_ or a[..., 1].max() >= ny
        ):
            raise StoreError(
                path, f"labels {name}: c_pitch must be in [0, {np_}), c_yaw in [0, {ny})"
            )
        a = np.ascontiguousarray(a, dtype=np.uint8)
        if self.shards is not None:
            # not atomic: the done-record below commits the object (none: labelled again)
            self.shards.write((i, 0, 0), a, atomic=False)
        else:
            self.array[self.aspec.rows(i, c.views)] = a
        rec = DoneRecord(
            index=i,
            id=_object_id(path, i) if self.ids is None else self.ids[i],
            stage="label",
            spec=name,
            sha256=integrity.data_digest([a]),
            finished=_now(),
            host=socket.gethostname(),
            pid=os.getpid(),
            code_version=acbins.__version__,
        )
        # Not fsynced: labels are derived data, relabelled in seconds, and an fsync of the
        # record alone does not order the shard's data before it anyway (the record was the
        # largest cost of a label write: 19.0 vs 13.6 M labels/s, benchmarks/bench_label.py).
        # A power cut can so lose the last labels' records (they are labelled again) or leave
        # a record whose shard is short: `acbins validate` names it, --overwrite redoes it.
        records.put(path, layout.record_key(layout.DONE, i, name), rec, durable=False)
        records.remove(path, layout.record_key(layout.FAILURES, i, name))
        return rec


def write_labels(path: str | Path, bins: BinSpec, index: int, labels: np.ndarray) -> DoneRecord:
    """Write object ``index``'s labels ``(V, G, 2)`` ``[c_pitch, c_yaw]`` (camera-frame approach
    bins) of resolution ``bins``, then its label done-record. For many objects, one
    :class:`LabelWriter` is cheaper."""
    return LabelWriter(path, bins).write(index, labels)


def delete_labels(store: str | Path, bins: BinSpec) -> None:
    """Remove ``labels/{bins.name}`` and its done and failure records (for ``overwrite``)."""
    root, spec_name = Path(store).absolute(), bins.name
    for rel in (
        f"labels/{spec_name}",
        layout.record_dir(layout.DONE, spec_name),
        layout.record_dir(layout.FAILURES, spec_name),
    ):
        shutil.rmtree(root / rel, ignore_errors=True)
