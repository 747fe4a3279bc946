"""Per-object done and failure records, stored as tiny zarr groups (``done/000042/zarr.json``).

Each record is one key of its own, written atomically (temporary file, then ``os.replace``), so
many processes can record different objects at once; a reader never sees a half-written record,
and a process killed mid-write leaves no record (its object is then redone on resume).
"""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ValidationError

from acbins.store import layout
from acbins.store.errors import StoreError
from acbins.store.schema import FailureRecord

M = TypeVar("M", bound=BaseModel)


def group_document(attributes: dict) -> bytes:
    """A zarr v3 group's ``zarr.json`` holding ``attributes``."""
    doc = {"zarr_format": 3, "node_type": "group", "attributes": attributes}
    return (json.dumps(doc, indent=2, sort_keys=True, ensure_ascii=False) + "\n").encode()


def atomic_write(path: Path, data: bytes, *, durable: bool = True) -> None:
    """Write ``data`` to ``path`` so that readers see either nothing or all of it; ``durable``
    also fsyncs it before it appears."""
    path.parent.mkdir(parents=True, exist_ok=True)
    # zarr's own LocalStore names its partial files the same way.
    tmp = path.with_suffix(f".{uuid.uuid4().hex}.partial")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            if durable:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def ensure_group(store: Path, key: str) -> None:
    """Create the (attribute-less) group ``key`` and its parents if missing."""
    parts = key.split("/")
    for i in range(1, len(parts) + 1):
        p = store.joinpath(*parts[:i], "zarr.json")
        if not p.exists():
            atomic_write(p, group_document({}))


def put(store: Path, key: str, record: BaseModel, *, durable: bool = True) -> None:
    """Write ``record`` as the attributes of group ``key`` (its parent group must exist);
    ``durable``: fsynced before it appears (see :func:`atomic_write`)."""
    doc = group_document(record.model_dump(mode="json"))
    atomic_write(store / key / "zarr.json", doc, durable=durable)


def remove(store: Path, key: str) -> None:
    """Remove the record group ``key`` if present."""
    d = store / key
    (d / "zarr.json").unlink(missing_ok=True)
    try:
        d.rmdir()
    except FileNotFoundError:
        pass
    except OSError:  # not empty: someone is writing a new record there right now; keep it
        pass


def get(store: Path, key: str, model: type[M]) -> M | None:
    """The record at ``key``, or None if absent or unreadable (then its object is not done)."""
    try:
        doc = json.loads((store / key / "zarr.json").read_bytes())
        return model.model_validate(doc["attributes"])
    except (
        FileNotFoundError,
        NotADirectoryError,
        json.JSONDecodeError,
        KeyError,
        TypeError,
        ValidationError,
    ):
        return None


def indices(store: Path, kind: str, spec: str | None = None) -> list[int]:
    """Object indices that have a record of ``kind`` (sorted); only the presence is checked."""
    d = store / layout.record_dir(kind, spec)
    try:
        entries = list(os.scandir(d))
    except FileNotFoundError:
        return []
    out = []
    for e in entries:
        if e.name.isdigit() and os.path.exists(os.path.join(e.path, "zarr.json")):
            out.append(int(e.name))
    return sorted(out)


def all_records(store: Path, kind: str, model: type[M], spec: str | None = None) -> dict[int, M]:
    """Every readable record of ``kind``, keyed by object index."""
    out = {}
    for i in indices(store, kind, spec):
        rec = get(store, layout.record_key(kind, i, spec), model)
        if rec is not None:
            out[i] = rec
    return out


def require_label_spec(path: Path, spec_name: str) -> None:
    """Raise :class:`StoreError` unless ``create_labels`` made ``spec_name``'s record groups."""
    if not (path / layout.record_dir(layout.DONE, spec_name) / "zarr.json").is_file():
        raise StoreError(path, f"label spec {spec_name!r} was not created (create_labels first)")


def done_indices(path: str | Path, spec_name: str | None = None) -> list[int]:
    """Sorted indices of the objects whose data (or ``spec_name`` labels) are done."""
    return indices(Path(path).absolute(), layout.DONE, spec_name)


def failures(path: str | Path, spec_name: str | None = None) -> dict[int, FailureRecord]:
    """The failure records (of the data stages, or of ``spec_name``'s labels), by index."""
    return all_records(Path(path).absolute(), layout.FAILURES, FailureRecord, spec_name)
