"""Helpers for the reliability tests: a real Dask cluster (``dask scheduler`` and ``dask worker``
processes on 127.0.0.1, bounded in time), the ``acbins`` command as a subprocess, and whole-store
comparisons (every array of two stores, bit for bit).

Every process started here runs in a session of its own, so the test can stop exactly what it
started (its process group: a nanny and the worker it spawned) and nothing else.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import zarr
from zarr.storage import LocalStore

from acbins.pipeline.engine import THREAD_ENV
from acbins.store import DoneRecord, layout, records

DASK = Path(sys.executable).with_name("dask")  # the venv's own command
HOST = "127.0.0.1"
# Outer bounds, should a test die without stopping its cluster: a scheduler with no client and
# no work exits after IDLE_TIMEOUT, a worker after LIFETIME or DEATH_TIMEOUT without a scheduler.
IDLE_TIMEOUT = "120s"
LIFETIME = "900s"
DEATH_TIMEOUT = "30"
START_TIMEOUT_S = 90.0


def cli_env(**extra: str) -> dict[str, str]:
    """This environment plus one thread per BLAS/Mesa pool (the machine is shared)."""
    return {**os.environ, **THREAD_ENV, **extra}


def acbins_cmd(*args: str | os.PathLike) -> list[str]:
    return [sys.executable, "-m", "acbins.cli", *map(str, args)]


def run_acbins(*args: str | os.PathLike, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    """``acbins ARGS`` as a subprocess (stdout and stderr captured as text)."""
    kw.setdefault("env", cli_env())
    return subprocess.run(acbins_cmd(*args), capture_output=True, text=True, timeout=timeout, **kw)


def stop_group(proc: subprocess.Popen, grace_s: float = 10.0) -> None:
    """Stop ``proc`` and everything in its process group: SIGTERM, then SIGKILL."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        try:
            proc.wait(grace_s)
            return
        except subprocess.TimeoutExpired:
            continue
    proc.wait(grace_s)


def group_alive(pgid: int) -> list[int]:
    """Pids (not zombies) still in process group ``pgid``."""
    alive = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[2]) == pgid and fields[0] != "Z":
            alive.append(int(d.name))
    return alive


class DaskCluster:
    """``dask scheduler`` plus ``n_workers`` ``dask worker`` processes (``--nthreads 1``, with
    a nanny) on 127.0.0.1: free ports (``--port 0``, the address read back from the scheduler
    file), dashboards on 127.0.0.1 too. ``worker_env`` is the workers' environment (default:
    this one without the thread variables, so what the nanny sets is what they get)."""

    def __init__(
        self, workdir: Path, n_workers: int = 2, worker_env: dict[str, str] | None = None
    ) -> None:
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.n_workers = n_workers
        env = worker_env
        if env is None:
            env = {k: v for k, v in os.environ.items() if k not in THREAD_ENV}
        self.worker_env = env
        self.scheduler: subprocess.Popen | None = None
        self.workers: dict[str, subprocess.Popen] = {}
        self.address = ""
        self.client = None

    def _popen(self, name: str, args: list[str], env: dict[str, str]) -> subprocess.Popen:
        log = open(self.workdir / f"{name}.log", "ab")
        try:
            return subprocess.Popen(
                [str(DASK), *args], stdout=log, stderr=subprocess.STDOUT, env=env,
                start_new_session=True, cwd=self.workdir,
            )
        finally:
            log.close()  # the child has its own copy

    def start(self) -> DaskCluster:
        sched_file = self.workdir / "scheduler.json"
        self.scheduler = self._popen(
            "scheduler",
            ["scheduler", "--host", HOST, "--port", "0", "--dashboard-address", f"{HOST}:0",
             "--scheduler-file", str(sched_file), "--idle-timeout", IDLE_TIMEOUT],
            dict(os.environ),
        )
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self.address:
            if self.scheduler.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"dask scheduler did not start: {self.log('scheduler')}")
            with contextlib.suppress(FileNotFoundError, json.JSONDecodeError):
                self.address = json.loads(sched_file.read_text())["address"]
            time.sleep(0.1)
        assert self.address.startswith(f"tcp://{HOST}:"), self.address
        for k in range(self.n_workers):
            self.start_worker(f"w{k}")
        from distributed import Client

        self.client = Client(self.address, timeout="30s")
        self.client.wait_for_workers(self.n_workers, timeout=START_TIMEOUT_S)
        return self

    def start_worker(self, name: str) -> None:
        self.workers[name] = self._popen(
            name,
            ["worker", self.address, "--nthreads", "1", "--nworkers", "1", "--host", HOST,
             "--dashboard-address", f"{HOST}:0", "--name", name,
             "--death-timeout", DEATH_TIMEOUT, "--lifetime", LIFETIME,
             "--local-directory", str(self.workdir / name)],
            self.worker_env,
        )

    def log(self, name: str) -> str:
        p = self.workdir / f"{name}.log"
        return p.read_text(errors="replace")[-3000:] if p.exists() else "(no log)"

    def worker_pids(self) -> dict[str, int]:
        """Worker address -> pid of the worker process (the nanny's child)."""
        return self.client.run(os.getpid)

    def worker_names(self) -> dict[str, str]:
        """Worker address -> its ``--name``."""
        return {a: w["name"] for a, w in self.client.scheduler_info()["workers"].items()}

    def executing(self) -> dict[str, list[str]]:
        """Worker address -> keys of the tasks it is running right now (not just assigned)."""

        def keys(dask_worker) -> list[str]:
            return [str(ts.key) for ts in dask_worker.state.executing]

        return self.client.run(keys)

    def stop(self) -> None:
        if self.client is not None:
            with contextlib.suppress(Exception):
                self.client.close(timeout=10)
            self.client = None
        for proc in self.workers.values():
            stop_group(proc)
        if self.scheduler is not None:
            stop_group(self.scheduler)

    def __enter__(self) -> DaskCluster:
        try:
            return self.start()
        except BaseException:
            self.stop()
            raise

    def __exit__(self, *exc: object) -> None:
        self.stop()


def store_arrays(path: Path) -> dict[str, np.ndarray]:
    """Every array of the store at ``path`` (records are groups, not arrays), by its name."""
    root = zarr.open_group(LocalStore(path, read_only=True), mode="r")
    return {
        name: node[...]
        for name, node in root.members(max_depth=None)
        if isinstance(node, zarr.Array)
    }


def assert_same_store(a: Path, b: Path, skip: tuple[str, ...] = ()) -> list[str]:
    """Both stores hold the same arrays (names, dtypes, shapes, values, bit for bit), but for
    those whose name starts with one of ``skip``; returns the names compared."""
    x, y = store_arrays(a), store_arrays(b)
    x = {k: v for k, v in x.items() if not k.startswith(skip)} if skip else x
    y = {k: v for k, v in y.items() if not k.startswith(skip)} if skip else y
    assert sorted(x) == sorted(y)
    for name in sorted(x):
        assert x[name].dtype == y[name].dtype, name
        assert np.array_equal(x[name], y[name]), name
    return sorted(x)


def done_records(path: Path, spec: str | None = None) -> dict[int, DoneRecord]:
    """The store's done-records (of the data, or of label spec ``spec``), by object index."""
    return records.all_records(Path(path), layout.DONE, DoneRecord, spec)
