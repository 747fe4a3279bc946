"""Fault injection, processes: the run SIGKILLed mid-way resumes to the same store, and two
runs on one store through different names (a symlink, a symlinked parent) cannot both write.

(A worker SIGKILLed mid-run: tests/test_reliability_cluster.py, which kills one on a real
``dask worker`` cluster; read-only and full disks: tests/test_reliability_store.py.)
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from faults_helpers import run_main
from pipeline_helpers import make_source
from reliability_helpers import acbins_cmd, assert_same_store, cli_env

import acbins.store as S
from acbins.pipeline.render import run_render
from acbins.store.errors import StoreLocked
from acbins.store.lock import StoreLock, lock_path
from acbins.store.validate import validate

SETTINGS = dict(views=30, grasps=40, points=64, width=96, height=96, backend="raycast", seed=2)
ARGS = ["--views", "30", "--grasps", "40", "--points", "64", "--width", "96", "--height", "96",
        "--seed", "2"]


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    cats = ("Box", "Ball", "Can", "Box", "Ball", "Can")
    return make_source(tmp_path_factory.mktemp("src") / "src", categories=cats, n_grasps=30)


@pytest.mark.slow
def test_the_run_sigkilled_mid_way_resumes_to_the_same_store(source, client, tmp_path):
    reference = tmp_path / "ref.zarr"
    assert run_render(source, reference, SETTINGS, client=client).done == 6
    out = tmp_path / "s.zarr"
    cmd = acbins_cmd("render", source, "--out", out, *ARGS, "--workers", "1", "--no-progress")
    run = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           env=cli_env(), start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not (out.is_dir() and S.done_indices(out)):
            assert run.poll() is None, "the run ended before it could be killed"
            assert time.monotonic() < deadline, "no object was done in time"
            time.sleep(0.02)
    finally:
        os.killpg(run.pid, signal.SIGKILL)  # the driver, its nanny and its worker
        run.wait(timeout=30)
    done = S.done_indices(out)
    assert 1 <= len(done) < 6, done  # killed mid-way
    assert lock_path(out).exists()  # left behind: stale, and taken over below
    r = subprocess.run([*cmd[:-1], "--json"], capture_output=True, text=True, env=cli_env(),
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert validate(out) == []
    assert_same_store(reference, out)
    assert not lock_path(out).exists()


@pytest.mark.parametrize("alias", ["symlink", "symlinked parent", "dot-dot"])
def test_two_runs_on_one_store_through_aliases_cannot_both_write(source, tmp_path, capsys,
                                                                 alias):
    real = tmp_path / "data" / "s.zarr"
    real.parent.mkdir()
    if alias == "symlink":
        other = tmp_path / "alias.zarr"
        os.symlink(real, other)
    elif alias == "symlinked parent":
        os.symlink(real.parent, tmp_path / "data2")
        other = tmp_path / "data2" / "s.zarr"
    else:
        other = tmp_path / "data" / ".." / "data" / "s.zarr"
    with StoreLock(real):  # the first run holds its store
        with pytest.raises(StoreLocked, match="in use"):
            run_render(source, other, SETTINGS, workers=1)
        code, text = run_main(capsys, "render", source, "--out", other, *ARGS, "--workers", "1",
                              "--no-progress")
        assert code == 2 and "in use" in text and str(os.getpid()) in text, text
    assert not real.exists() or not S.done_indices(real)  # the refused runs wrote nothing
