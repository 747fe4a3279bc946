"""The store's writer lock: one writing run (one driver process) per store at a time.

The lock is the file ``<store>.lock`` *next to* the store directory (inside it, a non-zarr file
would make zarr's member listing warn, and ``create_store(overwrite=True)`` deletes the store's
contents while the lock is held). It holds JSON ``{pid, host, started, token}``.

How it works, and why two mechanisms:

* ``os.open(O_CREAT | O_EXCL)`` creates the file: exactly one process wins, on any filesystem.
* The holder keeps the file open with an exclusive ``fcntl.flock``. The kernel drops a flock
  when its process dies, however it dies, so a flock that can be taken means "no live holder".
* A lock file whose flock can be taken is *stale* only if its holder is on this host and its
  pid is dead (``os.kill(pid, 0)``); then it is taken over. Another host's lock is never taken
  over automatically (its pid means nothing here): the error says which file to remove.
* Takeover holds the flock on the stale file while unlinking it, and every acquirer checks,
  after taking a flock, that the path still names the inode it locked; so two processes taking
  over the same stale lock cannot both win.

The workers of a run (Dask processes) write objects under their driver's lock; they never take
it. The lock is released by :meth:`StoreLock.release`, on leaving the ``with`` block, and at
interpreter exit.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import fcntl
import json
import os
import socket
import time
import uuid
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from acbins.outputs import resolved
from acbins.store.errors import StoreLocked

# A lock file still empty after this long was left by a process that died between creating and
# writing it.
_EMPTY_GRACE_S = 2.0


@dataclass(frozen=True)
class LockHolder:
    """Who holds a store lock: process id, host name and start time (ISO 8601, UTC)."""

    pid: int
    host: str
    started: str
    token: str = ""

    def describe(self) -> str:
        return f"pid {self.pid} on host {self.host}, since {self.started}"


def lock_path(store: str | Path) -> Path:
    """The lock file of ``store``: ``<store>.lock`` beside it, named after the *resolved* path
    (symlinks followed), so two runs that reach one store through different aliases take the
    same lock."""
    p = resolved(store)
    return p.with_name(p.name + ".lock")


def read_holder(store: str | Path) -> LockHolder | None:
    """The current holder recorded in the lock file, or None if there is no (readable) lock."""
    try:
        return _parse(lock_path(store).read_bytes())
    except FileNotFoundError:
        return None


def _parse(data: bytes) -> LockHolder | None:
    try:
        d = json.loads(data)
        return LockHolder(int(d["pid"]), str(d["host"]), str(d["started"]), str(d.get("token", "")))
    except (ValueError, KeyError, TypeError):
        return None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, belongs to someone else
        return True
    return True


def _flock(fd: int) -> bool:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as e:
        if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            return False
        raise
    return True


def _same_inode(fd: int, path: Path) -> bool:
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return False
    fst = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (fst.st_dev, fst.st_ino)


class StoreLock:
    """Exclusive writer lock of one store; a context manager.

    ``StoreLock(path).acquire()`` raises :class:`StoreLocked` naming the holder (pid, host,
    start time) when another live process holds it.
    """

    def __init__(self, store: str | Path, *, what: str = "store", recover: bool = True) -> None:
        self.store = Path(store).absolute()
        self.what = what  # names the locked output in messages ("store", "relabel output")
        # a store's lock, once taken, finishes an interrupted in-place replacement of it
        # (acbins.store.swap.recover): every writing command goes through here first
        self.recover = recover
        self.path = lock_path(self.store)
        self.holder: LockHolder | None = None
        self._fd: int | None = None
        self._owner_pid: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None and self._owner_pid == os.getpid()

    def acquire(self) -> StoreLock:
        if self.held:
            return self
        self.path.parent.mkdir(parents=True, exist_ok=True)
        deadline = time.monotonic() + 10.0
        while True:
            if self._try_create():
                if self.recover:
                    self._recover()
                return self
            self._check_existing()  # raises if held; returns after removing a stale lock
            if time.monotonic() > deadline:  # pragma: no cover - only under pathological churn
                raise StoreLocked(self.store, f"could not take the lock {self.path}")

    def _recover(self) -> None:
        from acbins.store import swap  # imports nothing of the lock's

        try:
            swap.recover(self.store)
        except BaseException:
            self.release()
            raise

    def _try_create(self) -> bool:
        try:
            fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        if not _flock(fd):  # pragma: no cover - someone flocked our fresh file: not an acbins lock
            os.close(fd)
            return False
        holder = LockHolder(
            os.getpid(),
            socket.gethostname(),
            datetime.now(UTC).isoformat(timespec="seconds"),
            uuid.uuid4().hex,
        )
        os.write(fd, json.dumps(holder.__dict__).encode() + b"\n")
        os.fsync(fd)
        self._fd, self._owner_pid, self.holder = fd, os.getpid(), holder
        atexit.register(self.release)
        return True

    def _check_existing(self) -> None:
        """Raise if the existing lock file has a live holder; remove it if stale."""
        try:
            fd = os.open(self.path, os.O_RDWR)
        except FileNotFoundError:
            return  # released meanwhile: try again
        try:
            if not _flock(fd):
                raise self._locked_error()
            if not _same_inode(fd, self.path):
                return  # replaced meanwhile: try again
            holder = _parse(_read_all(fd))
            here = socket.gethostname()
            if holder is None:
                age = time.time() - os.fstat(fd).st_mtime
                if age < _EMPTY_GRACE_S:
                    time.sleep(0.05)  # its creator is about to write it
                    return
            elif holder.host != here:
                raise StoreLocked(
                    self.store,
                    f"{self.what} is locked by {holder.describe()} (another host; cannot tell if "
                    f"it is alive). If no run is writing this {self.what}, remove {self.path}",
                )
            elif _pid_alive(holder.pid):
                # Alive but no flock: a filesystem without flock support, or a process that
                # inherited the pid; either way, do not take it.
                raise self._locked_error(holder)
            # Stale: dead pid on this host, or an empty file left by a crash. We hold its flock,
            # so no one else can be removing it now.
            os.unlink(self.path)
        finally:
            os.close(fd)

    def _locked_error(self, holder: LockHolder | None = None) -> StoreLocked:
        holder = holder or read_holder(self.store)
        who = holder.describe() if holder else "another process"
        return StoreLocked(
            self.store,
            f"{self.what} is in use by {who} (lock file {self.path}); wait for it to finish",
        )

    def release(self) -> None:
        """Release the lock if this process holds it (a forked child never releases it)."""
        if not self.held:
            return
        fd, self._fd = self._fd, None
        assert fd is not None
        with contextlib.suppress(FileNotFoundError):
            if _same_inode(fd, self.path):
                os.unlink(self.path)
        os.close(fd)
        self.holder = None
        atexit.unregister(self.release)

    def __enter__(self) -> StoreLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def _read_all(fd: int) -> bytes:
    os.lseek(fd, 0, os.SEEK_SET)
    chunks = []
    while True:
        b = os.read(fd, 65536)
        if not b:
            return b"".join(chunks)
        chunks.append(b)


def store_lock(store: str | Path) -> StoreLock:
    """The writer lock of ``store``, to use as ``with store_lock(path): ...``."""
    return StoreLock(store)
