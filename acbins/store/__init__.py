"""The Zarr store: schema, layout, writer, reader and writer lock (DESIGN.md, "The store").

``acbins.store.open(path)`` opens a store read-only; the pipeline writes with
:func:`create_store`, :func:`write_object`, :func:`write_failure`, :func:`create_labels` and
:func:`write_labels`, under :func:`store_lock`.
"""

from acbins.store.errors import (
    StoreError,
    StoreLocked,
    StoreMismatch,
    StoreVersionError,
    StoreWriteError,
)
from acbins.store.label_writer import LabelWriter, create_labels, delete_labels, write_labels
from acbins.store.lock import LockHolder, StoreLock, read_holder, store_lock
from acbins.store.reader import GraspBlock, ObjectTable, Store, ViewBlock, load_attrs, open_store
from acbins.store.records import done_indices, failures
from acbins.store.schema import (
    FORMAT_VERSION,
    Counts,
    DoneRecord,
    FailureRecord,
    IntrinsicsModel,
    LabelSpec,
    RenderSettings,
    RootAttrs,
    SourceInfo,
    parse_spec_name,
    spec_name,
    write_json_schemas,
)
from acbins.store.writer import ObjectData, ObjectEntry, create_store, write_failure, write_object

open = open_store  # acbins.store.open(path), as the brief names it

__all__ = [
    "FORMAT_VERSION",
    "Counts",
    "DoneRecord",
    "FailureRecord",
    "GraspBlock",
    "IntrinsicsModel",
    "LabelSpec",
    "LabelWriter",
    "LockHolder",
    "ObjectData",
    "ObjectEntry",
    "ObjectTable",
    "RenderSettings",
    "RootAttrs",
    "SourceInfo",
    "Store",
    "StoreError",
    "StoreLock",
    "StoreLocked",
    "StoreMismatch",
    "StoreVersionError",
    "StoreWriteError",
    "ViewBlock",
    "create_labels",
    "create_store",
    "delete_labels",
    "done_indices",
    "failures",
    "load_attrs",
    "open",
    "open_store",
    "parse_spec_name",
    "read_holder",
    "spec_name",
    "store_lock",
    "write_failure",
    "write_json_schemas",
    "write_labels",
    "write_object",
]
