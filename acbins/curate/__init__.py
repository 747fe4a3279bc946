"""Curation of stores: new stores made from others (select, split, merge) with their lineage,
and exports to formats other training code reads (WebDataset, Parquet).

* :mod:`acbins.curate.select` - filters, pure functions over the object table and per-view
  arrays, giving which objects and views a derived store keeps;
* :mod:`acbins.curate.split` - deterministic train/test splits by object or by category;
* :mod:`acbins.curate.merge` - which stores may be merged, and which objects are duplicates;
* :mod:`acbins.curate.derive` - builds a derived store beside its place and renames it in
  (shard files hard-linked, or copied across file systems; objects whose views are filtered
  have only their own shards rewritten);
* :mod:`acbins.curate.operations` - select_store, split_store, merge_stores (check, plan,
  derive);
* :mod:`acbins.curate.export` - one sample per view, to WebDataset tars or Parquet files;
* :mod:`acbins.curate.output` - refusing output paths that exist or lie inside an input.

The lineage model is the store's (:mod:`acbins.store.schema`, ``LineageStep``), its identity,
counts and checks :mod:`acbins.store.lineage`'s (``acbins validate`` uses them).

Per-object work runs through a ``mapper(fn, items) -> list`` (default: this process), so the
pipeline can hand it to the Dask engine without this package importing it.
"""

from acbins.curate.errors import CurateError

__all__ = ["CurateError"]
