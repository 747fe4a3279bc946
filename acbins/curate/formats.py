"""The export formats of ``acbins export`` (named here, without pyarrow or webdataset, so that
the CLI lists them in ``--help`` without importing either)."""

from __future__ import annotations

from enum import StrEnum


class ExportFormat(StrEnum):
    """One sample per view: WebDataset tar shards, or Parquet files."""

    webdataset = "webdataset"
    parquet = "parquet"


FORMATS: tuple[str, ...] = tuple(f.value for f in ExportFormat)
