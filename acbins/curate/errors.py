"""The error of refused curation input (exit code 2 in the CLI)."""

from __future__ import annotations

from acbins.errors import AcbinsError


class CurateError(AcbinsError, ValueError):
    """Refused input of select, split, merge or export: a filter that keeps nothing, a
    malformed glob, stores that cannot be merged, an output path that exists. Nothing was
    written."""
