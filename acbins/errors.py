"""Errors that name the file and what is wrong with it."""

from __future__ import annotations

from pathlib import Path


class AcbinsError(Exception):
    """Base class of the errors acbins raises on purpose."""


class SourceError(AcbinsError, ValueError):
    """A source file (grasp file, mesh) is missing, unreadable or holds invalid data.

    ``str(err)`` is ``"<path>: <reason>"`` so a user sees at once which file and what.
    """

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")

    def __reduce__(self):  # keep it picklable across Dask workers
        return (type(self), (self.path, self.reason))
