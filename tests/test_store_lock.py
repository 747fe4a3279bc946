"""The store's writer lock: refuses a live second holder, takes over a stale one."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import socket
import subprocess
import sys
import textwrap

import pytest

from acbins.store import StoreLock, StoreLocked, read_holder, store_lock
from acbins.store.lock import lock_path

HOLD = textwrap.dedent(
    """
    import sys, time
    from acbins.store import store_lock
    with store_lock(sys.argv[1]):
        print("held", flush=True)
        sys.stdin.readline()
    """
)


TRY = textwrap.dedent(
    """
    import sys
    from acbins.store import StoreLock, StoreLocked
    lk = StoreLock(sys.argv[1])
    try:
        lk.acquire()
    except StoreLocked:
        print("refused", flush=True)
    else:
        print("won", flush=True)
        sys.stdin.readline()
        lk.release()
    """
)


def _dead_pid() -> int:
    p = mp.get_context("spawn").Process(target=int)
    p.start()
    p.join(60)
    return p.pid


def test_lock_is_exclusive_and_released(tmp_path):
    store = tmp_path / "s.zarr"
    with store_lock(store) as lk:
        assert lk.held
        h = read_holder(store)
        assert h is not None and h.pid == os.getpid() and h.host == socket.gethostname()
        assert lock_path(store).exists()
    assert not lock_path(store).exists()
    assert read_holder(store) is None


def test_second_holder_in_another_process_is_refused(tmp_path):
    store = tmp_path / "s.zarr"
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(store)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(StoreLocked) as e:
            StoreLock(store).acquire()
        msg = str(e.value)
        assert f"pid {proc.pid}" in msg and socket.gethostname() in msg and "since" in msg
        assert str(store) in msg
    finally:
        proc.stdin.close()
        proc.wait(60)
        proc.stdout.close()
    assert proc.returncode == 0
    with store_lock(store) as lk:  # released on exit: free again
        assert lk.held


def test_second_holder_in_the_same_process_is_refused(tmp_path):
    store = tmp_path / "s.zarr"
    with store_lock(store), pytest.raises(StoreLocked, match=f"pid {os.getpid()}"):
        StoreLock(store).acquire()


def test_lock_of_a_killed_holder_is_taken_over(tmp_path):
    store = tmp_path / "s.zarr"
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(store)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout.readline().strip() == "held"
    proc.kill()  # no cleanup runs: the lock file stays behind
    proc.wait(60)
    proc.stdin.close()
    proc.stdout.close()
    assert read_holder(store).pid == proc.pid
    with store_lock(store) as lk:
        assert read_holder(store).pid == os.getpid()
        assert lk.held


def test_stale_lock_file_with_dead_pid_is_taken_over(tmp_path):
    store = tmp_path / "s.zarr"
    stale = {"pid": _dead_pid(), "host": socket.gethostname(), "started": "2020-01-01T00:00:00"}
    lock_path(store).write_text(json.dumps(stale))
    with store_lock(store):
        assert read_holder(store).pid == os.getpid()


def test_lock_of_another_host_is_not_taken_over(tmp_path):
    store = tmp_path / "s.zarr"
    other = {"pid": _dead_pid(), "host": "some-other-node", "started": "2020-01-01T00:00:00"}
    lock_path(store).write_text(json.dumps(other))
    with pytest.raises(StoreLocked, match=r"some-other-node.*remove"):
        StoreLock(store).acquire()
    assert lock_path(store).exists()


def test_live_pid_without_flock_is_not_taken_over(tmp_path):
    store = tmp_path / "s.zarr"
    alive = {"pid": os.getppid(), "host": socket.gethostname(), "started": "2020-01-01T00:00:00"}
    lock_path(store).write_text(json.dumps(alive))
    with pytest.raises(StoreLocked, match=f"pid {os.getppid()}"):
        StoreLock(store).acquire()


def test_forked_child_does_not_release_the_parents_lock(tmp_path):
    store = tmp_path / "s.zarr"
    with store_lock(store) as lk:
        ctx = mp.get_context("fork")
        p = ctx.Process(target=lk.release)
        p.start()
        p.join(60)
        assert p.exitcode == 0
        assert lock_path(store).exists() and read_holder(store).pid == os.getpid()


def test_racing_takeovers_of_a_stale_lock_have_one_winner(tmp_path):
    store = tmp_path / "s.zarr"
    stale = {"pid": _dead_pid(), "host": socket.gethostname(), "started": "2020-01-01T00:00:00"}
    lock_path(store).write_text(json.dumps(stale))
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", TRY, str(store)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        for _ in range(4)
    ]
    try:
        # The winner holds the lock until its stdin closes, so every other one is refused.
        outcomes = [p.stdout.readline().strip() for p in procs]
    finally:
        for p in procs:
            p.stdin.close()
            p.wait(60)
            p.stdout.close()
    assert sorted(outcomes) == ["refused", "refused", "refused", "won"]
    assert not lock_path(store).exists()
