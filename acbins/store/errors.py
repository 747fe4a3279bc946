"""Errors of the store; each names the store path and what is wrong."""

from __future__ import annotations

import errno
from pathlib import Path

from acbins.errors import PathError


class StoreError(PathError):
    """A store is missing, malformed, or asked to do something it cannot.

    ``str(err)`` is ``"<store path>: <reason>"``.
    """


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
            "(--overwrite, overwrite=True from Python, replaces it; the store's settings "
            "resume it)",
        )

    def __reduce__(self):
        return (type(self), (self.path, self.setting, self.stored, self.asked))


class StoreVersionError(StoreError):
    """The store's format version cannot be read by this code."""


class StoreLocked(StoreError):
    """Another live process holds the store's writer lock."""


# errnos that mean the store's file system refuses writes (full, read-only, no permission): a
# run stops on them instead of recording every remaining object as failed
STORE_WRITE_ERRNOS = frozenset(
    {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG, errno.EACCES, errno.EPERM}
)


def is_store_write_error(exc: BaseException) -> bool:
    """Whether ``exc`` is the store's file system refusing a write (full, read-only, no
    permission), as opposed to something wrong with one object."""
    return isinstance(exc, OSError) and exc.errno in STORE_WRITE_ERRNOS


class StoreWriteError(StoreError):
    """The store cannot be written (full or read-only disk, no permission): the run stopped;
    what was done before it is kept and a re-run of the same command resumes."""


def stopped(store: str | Path, what: str, n_done: int) -> StoreWriteError:
    """The error a run raises when it stops because the store cannot be written."""
    return StoreWriteError(
        store,
        f"the store cannot be written, so the run stopped ({what}). Objects done before it "
        f"stay done ({n_done} in this run) and the store is left valid: free space or make it "
        "writable, then run the same command again to resume",
    )
