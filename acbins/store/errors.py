"""Errors of the store; each names the store path and what is wrong."""

from __future__ import annotations

from pathlib import Path

from acbins.errors import AcbinsError


class StoreError(AcbinsError, ValueError):
    """A store is missing, malformed, or asked to do something it cannot.

    ``str(err)`` is ``"<store path>: <reason>"``.
    """

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")

    def __reduce__(self):  # picklable across Dask workers
        return (type(self), (self.path, self.reason))


class StoreMismatch(StoreError):
    """An existing store was made with other settings than the ones asked for.

    ``setting`` is the dotted name of the first setting that differs (e.g. ``settings.views``).
    """

    def __init__(self, path: str | Path, setting: str, stored: object, asked: object) -> None:
        self.setting = setting
        self.stored = stored
        self.asked = asked
        super().__init__(
            path,
            f"store exists with different {setting}: store has {stored!r}, asked for {asked!r} "
            "(use overwrite to replace it, or the store's settings to resume)",
        )

    def __reduce__(self):
        return (type(self), (self.path, self.setting, self.stored, self.asked))


class StoreVersionError(StoreError):
    """The store's format version cannot be read by this code."""


class StoreLocked(StoreError):
    """Another live process holds the store's writer lock."""
