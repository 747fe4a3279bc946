"""A store in use, on a read-only disk, on a full disk: the run is refused or stopped with an
error that says what and where, and the store is left valid (and resumable once the disk is
fixed).

How the disks are made, honestly, when tests run as root (permission bits do not stop root):

* read-only: the kernel's immutable attribute (``chattr -R +i``, which stops root too: EPERM,
  where a read-only mount gives EROFS; both reach the same ``OSError`` path), or, when not
  root, the permission bits (EACCES). Skipped where neither stops a write.
* full: a file-size limit (``RLIMIT_FSIZE``) set inside the worker processes, so the kernel
  fails their writes with EFBIG part-way through an object, as a full disk fails them with
  ENOSPC; and, where this process may mount one, a real tmpfs with room for about one object
  beyond the store's own files, which fills up (ENOSPC).
No hook in the library: the real writer, records and zarr code meet the real errors.
"""

from __future__ import annotations

import contextlib
import os
import resource
import shutil
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from faults_helpers import read_only
from pipeline_helpers import make_source
from reliability_helpers import acbins_cmd, assert_same_store, cli_env, store_arrays
from typer.testing import CliRunner

import acbins.store as S
from acbins.cli.app import app
from acbins.pipeline.render import run_render
from acbins.store.lock import lock_path, read_holder
from acbins.store.validate import validate

SETTINGS = dict(views=5, grasps=40, points=96, width=80, height=80, backend="raycast", seed=3)
ARGS = ["--views", "5", "--grasps", "40", "--points", "96", "--width", "80", "--height", "80",
        "--seed", "3"]
runner = CliRunner()


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    return make_source(tmp_path_factory.mktemp("src") / "src", n_grasps=30)


@pytest.fixture(scope="module")
def reference(client, source, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "ref.zarr"
    assert run_render(source, out, SETTINGS, client=client).done == 3
    return out


def _render(source: Path, out: Path, client, *extra: str):
    return runner.invoke(app, ["render", str(source), "--out", str(out), *ARGS,
                               "--scheduler", client.scheduler.address, *extra])


def _squash(text: str) -> str:
    """``text`` without whitespace: rich wraps long messages at the terminal width."""
    return "".join(text.split())


def _says(output: str, *parts: str) -> bool:
    return all(_squash(p) in _squash(output) for p in parts)


def _state(out: Path):
    """What a refused or stopped run must not change: every array and the done set."""
    return store_arrays(out), S.done_indices(out)


def _same_state(out: Path, before) -> None:
    arrays, done = before
    now, now_done = _state(out)
    assert now_done == done and sorted(now) == sorted(arrays)
    for k in arrays:
        assert np.array_equal(now[k], arrays[k]), k


# --- a store in use ---------------------------------------------------------------------------


def test_a_second_render_on_a_store_in_use_is_refused_naming_the_holder(source, client, tmp_path):
    out = tmp_path / "s.zarr"
    first = subprocess.Popen(
        acbins_cmd("render", source, "--out", out, *ARGS, "--workers", "1", "--no-progress"),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=cli_env(),
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60
        while read_holder(out) is None:
            assert first.poll() is None and time.monotonic() < deadline, "no lock was taken"
            time.sleep(0.01)
        r = _render(source, out, client)
        assert first.poll() is None, "the first run ended before the second was tried"
    finally:
        _, first_err = first.communicate(timeout=120)
    assert r.exit_code == 2, r.output
    assert _says(r.output, "store is in use by", f"pid {first.pid} on host {socket.gethostname()}",
                 str(lock_path(out)))
    assert first.returncode == 0, first_err  # the first run was not disturbed, and finished
    assert S.open(out).done.all() and validate(out) == []
    again = _render(source, out, client)  # the lock went with its holder
    assert again.exit_code == 0, again.output


# --- read-only disks --------------------------------------------------------------------------


def test_a_read_only_disk_refuses_the_run_and_leaves_the_store_as_it_was(
    source, client, tmp_path
):
    disk = tmp_path / "disk"
    out = disk / "s.zarr"
    assert run_render(source, out, SETTINGS, client=client, limit=1).pending == 2
    before = _state(out)
    with read_only(disk):
        r = _render(source, out, client)
        assert r.exit_code == 2, r.output
        assert _says(r.output, "error:", str(lock_path(out)))
        assert _says(r.output, "Operation not permitted") or _says(r.output, "Permission denied")
    _same_state(out, before)
    assert validate(out) == []


def test_a_read_only_store_stops_the_run_clearly_and_resumes_once_writable(
    source, client, reference, tmp_path
):
    out = tmp_path / "s.zarr"
    assert run_render(source, out, SETTINGS, client=client, limit=1).pending == 2
    before = _state(out)
    with read_only(out):
        r = _render(source, out, client)
        assert r.exit_code == 2, r.output
        assert _says(r.output, "the store cannot be written, so the run stopped", "writing object",
                     "run the same command again to resume")
        assert _says(r.output, "Operation not permitted") or _says(r.output, "Permission denied")
    assert not lock_path(out).exists()  # released
    _same_state(out, before)
    assert validate(out) == []
    r = _render(source, out, client)
    assert r.exit_code == 0, r.output
    assert_same_store(reference, out)


# --- full disks -------------------------------------------------------------------------------


@contextlib.contextmanager
def worker_file_size_limit(client, limit: int):
    """Every worker process of ``client`` may write files of at most ``limit`` bytes (Python
    ignores SIGXFSZ, so the write fails with EFBIG instead of killing the worker)."""

    def set_soft_limit(n: int) -> int:
        soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
        resource.setrlimit(resource.RLIMIT_FSIZE, (n, hard))
        return soft

    before = client.run(set_soft_limit, limit)
    try:
        yield
    finally:
        for worker, soft in before.items():
            client.run(set_soft_limit, soft, workers=[worker])


def test_writes_failing_in_the_workers_stop_the_run_and_leave_the_store_valid(
    source, client, reference, tmp_path
):
    out = tmp_path / "s.zarr"
    with worker_file_size_limit(client, 1024), pytest.raises(S.StoreWriteError) as e:
        run_render(source, out, SETTINGS, client=client)
    msg = str(e.value)
    assert msg.startswith(f"{out}: the store cannot be written, so the run stopped")
    assert "[Errno 27] File too large" in msg and "writing object" in msg
    assert not lock_path(out).exists()
    assert S.done_indices(out) == [] and validate(out) == []
    resumed = run_render(source, out, SETTINGS, client=client)
    assert (resumed.done, resumed.failed) == (3, [])
    assert_same_store(reference, out)


@contextlib.contextmanager
def tmpfs(where: Path, size: int):
    """A tmpfs of ``size`` bytes mounted at ``where`` (skips where this process may not)."""
    where.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount command here")
    on = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                        capture_output=True, text=True)
    if on.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {on.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def _resize(disk: Path, size: int) -> None:
    subprocess.run(["mount", "-o", f"remount,size={size}", str(disk)], check=True)


def test_a_full_disk_stops_the_run_and_it_resumes_when_there_is_room(
    source, client, reference, tmp_path
):
    big = 4 << 20
    with tmpfs(tmp_path / "disk", big) as disk:
        out = disk / "s.zarr"
        assert run_render(source, out, SETTINGS, client=client, limit=0).pending == 3  # create
        st = os.statvfs(disk)
        used = (st.f_blocks - st.f_bfree) * st.f_frsize
        _resize(disk, used + 48 * 1024)  # room for about one object (~40 kB here) of three
        with pytest.raises(S.StoreWriteError) as e:
            run_render(source, out, SETTINGS, client=client)
        msg = str(e.value)
        assert "the store cannot be written" in msg and "No space left on device" in msg, msg
        assert not lock_path(out).exists()
        assert len(S.done_indices(out)) < 3 and validate(out) == []
        _resize(disk, big)  # room again
        resumed = run_render(source, out, SETTINGS, client=client)
        assert resumed.done + resumed.skipped == 3 and resumed.failed == []
        assert validate(out) == []
        assert_same_store(reference, out)
