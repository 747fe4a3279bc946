"""The Zarr store: schema, layout, writer, reader and writer lock (DESIGN.md, "The store").

``acbins.store.open(path)`` opens a store read-only; the pipeline writes with
:func:`create_store`, :func:`write_object`, :func:`write_failure`, :func:`create_labels` and
:func:`write_labels`, under :func:`store_lock`.

The names below are imported on first use (PEP 562), so a module that needs only the schema or
the errors (the CLI's option defaults, say) does not pay for zarr and the readers and writers.
"""

from __future__ import annotations

import importlib
from typing import Any

# name -> the submodule that defines it
_WHERE = {
    "StoreError": "errors",
    "StoreLocked": "errors",
    "StoreMismatch": "errors",
    "StoreVersionError": "errors",
    "StoreWriteError": "errors",
    "LabelWriter": "label_writer",
    "create_labels": "label_writer",
    "delete_labels": "label_writer",
    "write_labels": "label_writer",
    "LockHolder": "lock",
    "StoreLock": "lock",
    "read_holder": "lock",
    "store_lock": "lock",
    "GraspBlock": "reader",
    "ObjectTable": "reader",
    "Store": "reader",
    "ViewBlock": "reader",
    "load_attrs": "reader",
    "open_store": "reader",
    "done_indices": "records",
    "failures": "records",
    "FORMAT_VERSION": "schema",
    "Counts": "schema",
    "DoneRecord": "schema",
    "FailureRecord": "schema",
    "IntrinsicsModel": "schema",
    "LabelSpec": "schema",
    "RenderSettings": "schema",
    "RootAttrs": "schema",
    "SourceInfo": "schema",
    "write_json_schemas": "schema",
    "ObjectData": "writer",
    "ObjectEntry": "writer",
    "create_store": "writer",
    "write_failure": "writer",
    "write_object": "writer",
    "open": "reader",  # acbins.store.open(path), as the brief names it: open_store
}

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
    "read_holder",
    "store_lock",
    "write_failure",
    "write_json_schemas",
    "write_labels",
    "write_object",
]


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        value = getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"),
                        "open_store" if name == "open" else name)  # fmt: skip
        globals()[name] = value
        return value
    try:  # a submodule not imported yet: acbins.store.schema, acbins.store.layout, ...
        return importlib.import_module(f"{__name__}.{name}")
    except ModuleNotFoundError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
