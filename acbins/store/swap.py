"""Replacing a store in place (``acbins split STORE`` without ``--out``), safe against a crash
at any moment.

The new store is built in a work folder beside the store, ``.<name>.<hex>.split``, then swapped
in by :func:`swap_in`:

1. a journal ``.<name>.swap.json`` beside the store is written and fsynced: the work folder's
   name, the old folder's name, and the sha256 of the new store's root ``zarr.json`` (which
   tells the two stores apart: the new one's lineage has one more step);
2. where the file system can (Linux ``renameat2(RENAME_EXCHANGE)``: ext4, xfs, btrfs, tmpfs),
   the two folders are exchanged in one step, so the store is reachable at its path at every
   moment; elsewhere two renames (store -> old name, work -> store) leave a window in which
   only the journal says where it is;
3. the old store (now at the work or old name) is deleted, then the journal.

:func:`recover` finishes what a killed swap left: with a journal, it completes the swap when the
new store is intact (or puts the old one back when it is not) and deletes what is left;
without one, it deletes leftover work folders of this store (a split killed while building).
It runs, under the store's writer lock, whenever a writing command takes the lock
(:meth:`acbins.store.lock.StoreLock.acquire`) and when a reader finds the store missing with a
journal beside it; what it did is reported as a :class:`StoreRecovered` warning.

Paths are resolved first (symlinks followed): a symlink to a store keeps pointing at it, and
the store it names is the one replaced.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import hashlib
import json
import os
import re
import shutil
import uuid
import warnings
from pathlib import Path

from acbins.outputs import resolved

_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


class StoreRecovered(UserWarning):
    """An interrupted in-place replacement of a store was completed or rolled back."""


def journal_path(store: str | Path) -> Path:
    """The swap journal of ``store`` (resolved): ``.<name>.swap.json`` beside it."""
    p = resolved(store)
    return p.with_name(f".{p.name}.swap.json")


def work_path(store: str | Path, kind: str = "split") -> Path:
    """A fresh work folder name beside ``store`` (resolved): ``.<name>.<hex>.<kind>``."""
    p = resolved(store)
    return p.with_name(f".{p.name}.{uuid.uuid4().hex}.{kind}")


def _leftovers(store: Path) -> list[Path]:
    """Work folders of ``store``'s in-place replacements: ``.<name>.<hex>.split`` (and its
    own build folder, ``..<name>.<hex>.split.<hex>.creating``) and ``.<name>.<hex>.replaced``."""
    n, h = re.escape(store.name), "[0-9a-f]{32}"
    pat = re.compile(rf"^(\.{n}\.{h}\.(split|replaced)|\.\.{n}\.{h}\.split\.{h}\.creating)$")
    try:
        return sorted(p for p in store.parent.iterdir() if pat.match(p.name))
    except FileNotFoundError:
        return []


def _digest(store: Path) -> str | None:
    try:
        return hashlib.sha256((store / "zarr.json").read_bytes()).hexdigest()
    except (FileNotFoundError, NotADirectoryError):
        return None


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _exchange(a: Path, b: Path) -> bool:
    """Swap folders ``a`` and ``b`` in one step; False where the file system cannot."""
    libc = ctypes.CDLL(None, use_errno=True)
    fn = getattr(libc, "renameat2", None)
    if fn is None:
        return False
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(a))


def _write_journal(path: Path, doc: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        json.dump(doc, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


# seam for the fault tests: called between the steps of a swap with the step's name
_step_hook = None


def _step(name: str) -> None:
    if _step_hook is not None:
        _step_hook(name)


def swap_in(new: str | Path, store: str | Path, *, exchange: bool = True) -> Path:
    """Put the complete store at ``new`` (a work folder beside ``store``) in the place of the
    store at ``store`` (resolved), crash-safe (see the module); the old store is deleted.
    Call under the store's writer lock. ``exchange=False`` forces the two-rename way (the
    fallback of file systems without an atomic exchange). Returns the resolved store path."""
    store, new = resolved(store), Path(new)
    journal = journal_path(store)
    os.sync()  # the new store's metadata was written without fsync: on disk before the swap
    old = store.with_name(f".{store.name}.{uuid.uuid4().hex}.replaced")
    _write_journal(journal, {"store": store.name, "work": new.name, "old": old.name,
                             "new_sha256": _digest(new)})
    _step("journal")
    if exchange and _exchange(new, store):
        _fsync_dir(store.parent)
        _step("swapped")
        shutil.rmtree(new)  # now the old store
    else:
        os.rename(store, old)
        _step("moved old")
        os.rename(new, store)
        _fsync_dir(store.parent)
        _step("swapped")
        shutil.rmtree(old)
    _step("removed old")
    journal.unlink()
    return store


def recover(store: str | Path) -> str | None:
    """Finish what an interrupted :func:`swap_in` (or a split killed while building) left
    beside ``store``; call under the store's writer lock. Returns what was done (also
    warned as :class:`StoreRecovered`), or None when there was nothing to do."""
    store = resolved(store)
    journal = journal_path(store)
    msg = None
    if journal.is_file():
        try:
            doc = json.loads(journal.read_text())
            work, old = store.with_name(doc["work"]), store.with_name(doc["old"])
            want = doc["new_sha256"]
        except (OSError, ValueError, KeyError, TypeError):
            doc = None
        if doc is None:
            msg = f"{journal}: unreadable swap journal; removed it (the store was not changed)"
        elif _digest(store) == want:
            msg = "completed: the new store was already in place; removed the old one"
        elif _digest(work) == want:
            if store.exists():
                with contextlib.suppress(FileExistsError):
                    os.rename(store, old)
            os.rename(work, store)
            _fsync_dir(store.parent)
            msg = "completed: the new store is now in place"
        elif not store.exists() and old.is_dir():
            os.rename(old, store)
            _fsync_dir(store.parent)
            msg = "rolled back: the new store was incomplete; the old one is back in place"
        else:
            msg = "rolled back: the new store was incomplete; the store was left as it was"
        msg = f"{store}: an interrupted in-place replacement was {msg}"
    if msg is None and not store.exists():  # killed between two renames, before journals
        olds = sorted((p for p in _leftovers(store) if p.name.endswith(".replaced")
                       and _digest(p) is not None), key=lambda p: p.stat().st_mtime)
        if olds:
            os.rename(olds[-1], store)
            msg = (f"{store}: an interrupted in-place replacement was rolled back: the old store "
                   f"({olds[-1].name}) is back in place")
    removed = [p for p in _leftovers(store) if store.is_dir()]
    for p in removed:
        shutil.rmtree(p, ignore_errors=True)
    if journal.is_file():
        journal.unlink()
    if msg is None and removed:
        msg = (f"{store}: removed {len(removed)} work folder(s) left by a killed in-place split "
               f"({', '.join(p.name for p in removed)})")
    if msg is not None:
        warnings.warn(msg, StoreRecovered, stacklevel=3)
    return msg


def pending(store: str | Path) -> bool:
    """Whether ``store`` has a swap journal beside it (an interrupted replacement)."""
    return journal_path(store).is_file()


def finish_interrupted(store: str | Path) -> None:
    """Before a command looks at ``store``: finish an interrupted replacement of it (a journal
    beside it, or the store missing with its old copy beside it) by taking and releasing its
    lock, whose taking runs :func:`recover`. A live holder of the lock is left to finish its
    own swap. One ``stat`` when there is nothing to do."""
    from acbins.store.errors import StoreLocked
    from acbins.store.lock import StoreLock

    path = Path(store).absolute()
    if not pending(path) and (path.exists() or not leftover_old(path)):
        return
    with contextlib.suppress(StoreLocked):
        with StoreLock(path):
            pass


def leftover_old(store: str | Path) -> bool:
    """Whether an old store of ``store`` (``.<name>.<hex>.replaced``) lies beside it."""
    return any(p.name.endswith(".replaced") for p in _leftovers(resolved(store)))


__all__ = [
    "StoreRecovered",
    "finish_interrupted",
    "journal_path",
    "leftover_old",
    "pending",
    "recover",
    "swap_in",
    "work_path",
]
