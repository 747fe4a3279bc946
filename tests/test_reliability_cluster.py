"""A real Dask cluster (``dask scheduler`` + two ``dask worker`` processes on 127.0.0.1, started
and stopped here) runs ``acbins render`` and ``acbins label`` unchanged and writes the same store,
bit for bit, as a local run; a worker SIGKILLed in the middle of a run costs nothing but time.

On the built-in objects of ``acbins synth``. One module-scoped cluster and one local reference run
(~10 s each here); each test then runs the CLI as a subprocess with ``--scheduler``."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from datetime import UTC, datetime
from pathlib import Path

import pytest
from reliability_helpers import (
    DaskCluster,
    acbins_cmd,
    assert_same_store,
    cli_env,
    done_records,
    run_acbins,
)

import acbins.store as S
from acbins.pipeline import engine
from acbins.store.validate import validate
from acbins.synth.build import synth_folder

N_OBJECTS = 8
# ~0.5 s of work per object here: long enough to catch a task while it runs and kill its worker
ARGS = ("--views", "60", "--grasps", "200", "--points", "1024", "--seed", "7")
LABEL = ("--ny", "8", "--np", "4")
THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("src") / "src"
    synth_folder(out, objects=N_OBJECTS, grasps=200)
    return out


@pytest.fixture(scope="module")
def reference(source, tmp_path_factory) -> Path:
    """A local run (its own LocalCluster of 2 processes), labelled in threads."""
    out = tmp_path_factory.mktemp("ref") / "ref.zarr"
    r = run_acbins("render", source, "--out", out, *ARGS, "--workers", "2", "--json")
    assert r.returncode == 0, r.stderr
    r = run_acbins("label", out, *LABEL, "--json")
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    with DaskCluster(tmp_path_factory.mktemp("dask")) as c:
        yield c


def _summary(proc: subprocess.CompletedProcess) -> dict:
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return json.loads(proc.stdout)


@pytest.mark.cluster
@pytest.mark.slow
def test_render_and_label_on_an_external_cluster_equal_a_local_run(
    cluster, source, reference, tmp_path
):
    # The workers' environment lacked the thread variables; their nannies set them before the
    # worker processes started (distributed's pre-spawn-environ), so no warning is due.
    assert not set(THREAD_VARS) & set(cluster.worker_env)
    seen = cluster.client.run(lambda: {k: os.environ.get(k) for k in THREAD_VARS})
    assert all(v == dict.fromkeys(THREAD_VARS, "1") for v in seen.values()), seen
    assert engine.check_workers(cluster.client, "raycast") == {}

    # relative paths, as a user types them: the workers' working directory is another one
    out = tmp_path / "ext.zarr"
    rel_source = os.path.relpath(source, tmp_path)
    s = _summary(
        run_acbins("render", rel_source, "--out", "ext.zarr", *ARGS, "--scheduler",
                   cluster.address, "--json", cwd=tmp_path)
    )
    assert (s["done"], s["failed"], s["workers"], s["warnings"]) == (N_OBJECTS, [], 2, [])
    lab = _summary(run_acbins("label", "ext.zarr", *LABEL, "--scheduler", cluster.address,
                              "--json", cwd=tmp_path))
    assert (lab["labelled"], lab["engine"], lab["workers"]) == (N_OBJECTS, "dask", 2)

    names = assert_same_store(reference, out)
    assert {"labels/y8p4", "views/points", "views/grasps", "objects/id"} <= set(names)
    # and the work was done by the external workers, not by a cluster of the CLI's own
    pids = set(cluster.worker_pids().values())
    assert {r.pid for r in done_records(out).values()} <= pids
    assert {r.pid for r in done_records(out, "y8p4").values()} <= pids
    assert validate(out) == []


def _kill_mid_task(cluster: DaskCluster, out: Path, proc: subprocess.Popen, mode: str):
    """Wait until a render task is running while another object is already done, then SIGKILL
    the worker running it (``process``: the worker process, which its nanny replaces;
    ``node``: nanny and worker, as a lost machine). Returns the object's index, the killed
    pid and the worker's name."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        assert proc.poll() is None, "the run ended before a worker could be killed"
        if (out / "zarr.json").is_file() and done_records(out):
            running = [
                (addr, key)
                for addr, keys in cluster.executing().items()
                for key in keys
                if key.startswith("acbins-render-")
            ]
            # a task the scheduler still lists may have written its done-record already (its
            # result on the way): read the records after the listing and the worker's pid (a
            # round trip), right before the kill, and kill one not done yet
            pids, names = cluster.worker_pids(), cluster.worker_names()
            done = done_records(out)
            running = [(a, k) for a, k in running if int(k.rsplit("-", 1)[1]) not in done]
            if running:
                addr, key = running[0]
                pid, name = pids[addr], names[addr]
                killed_at = datetime.now(UTC)
                if mode == "process":
                    os.kill(pid, signal.SIGKILL)
                else:
                    os.killpg(cluster.workers[name].pid, signal.SIGKILL)
                    cluster.workers[name].wait(30)
                return int(key.rsplit("-", 1)[1]), pid, name, killed_at
        time.sleep(0.02)
    raise AssertionError("no render task was seen running")


@pytest.mark.cluster
@pytest.mark.slow
@pytest.mark.parametrize("mode", ["process", "node"])
def test_a_worker_killed_mid_run_loses_nothing(cluster, source, reference, tmp_path, mode):
    out = tmp_path / "s.zarr"
    proc = subprocess.Popen(
        acbins_cmd("render", source, "--out", out, *ARGS, "--scheduler", cluster.address,
                   "--json"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=cli_env(),
        start_new_session=True,
    )
    try:
        index, pid, name, killed_at = _kill_mid_task(cluster, out, proc, mode)
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(30)
    assert proc.returncode == 0, stdout + stderr
    s = json.loads(stdout)
    assert (s["done"], s["failed"], s["skipped"]) == (N_OBJECTS, [], 0)
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    # the object whose task died with its worker was computed again, by another process; or,
    # in the microseconds between the last look at the records and the kill, its task finished
    # (the record is then older than the kill): nothing was lost either way
    rec = done_records(out)[index]
    assert rec.pid != pid or rec.finished <= killed_at
    assert S.open(out).done.all()
    assert validate(out) == []
    assert_same_store(reference, out, skip=("labels/",))
    if mode == "node":  # give the module's cluster its second worker back
        cluster.start_worker(name)
    cluster.client.wait_for_workers(2, timeout=60)


def test_check_workers_names_what_a_worker_lacks(monkeypatch):
    """In-process workers (threads) share this environment: a BLAS pool of 8 threads, and
    OpenGL imported for another platform than the backend asks, are reported."""
    import sys

    from distributed import Client, LocalCluster

    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "8")
    monkeypatch.setenv("PYOPENGL_PLATFORM", "osmesa")
    monkeypatch.setitem(sys.modules, "OpenGL", sys.modules.get("OpenGL") or object())
    with (
        LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0")
        as lc,
        Client(lc) as c,
    ):
        (gl,) = engine.check_workers(c, "pyrender-egl").values()
        (raycast,) = engine.check_workers(c, "raycast").values()
    assert any(p.startswith("OPENBLAS_NUM_THREADS='8'") for p in gl)
    assert any("PYOPENGL_PLATFORM='osmesa'" in p and "pyrender-egl" in p for p in gl)
    assert any(p.startswith("OPENBLAS_NUM_THREADS='8'") for p in raycast)
    assert not any("OpenGL" in p for p in raycast)  # ray casting needs no GL


def test_a_relative_source_is_planned_by_absolute_paths(tmp_path, monkeypatch):
    """Workers of an existing cluster run in working directories of their own: the plan hands
    them absolute paths, whatever the driver was given."""
    from pipeline_helpers import make_source

    from acbins.pipeline.plan import plan_source

    make_source(tmp_path / "src", ("Box",), n_grasps=5)
    elsewhere = tmp_path / "worker-cwd"
    elsewhere.mkdir()

    def mapper(fn, paths):  # a worker whose working directory is not the driver's
        with monkeypatch.context() as m:
            m.chdir(elsewhere)
            return [fn(p) for p in paths]

    monkeypatch.chdir(tmp_path)
    plan = plan_source("src", mapper=mapper)
    (obj,) = plan.objects
    assert obj.ok, obj.error
    assert obj.grasp_path == str(tmp_path / "src" / "grasps" / Path(obj.grasp_path).name)
    assert plan.objects == plan_source(tmp_path / "src").objects  # as if given absolute


def test_a_gl_worker_renders_on_one_llvmpipe_thread_unless_told_otherwise(monkeypatch):
    """LP_NUM_THREADS takes effect when the first GL context is made, so a worker someone else
    started sets it then (and keeps a value it was given)."""
    import threading

    made = []
    import acbins.render.backends as backends

    # the engine imports make_renderer from there when a worker first renders
    monkeypatch.setattr(backends, "make_renderer", lambda *a: made.append(a) or object())

    def in_new_thread(backend: str) -> str | None:  # renderers are cached per thread
        seen = []
        t = threading.Thread(target=lambda: (engine.worker_renderer(backend, 8, 8),
                                             seen.append(os.environ.get("LP_NUM_THREADS"))))
        t.start()
        t.join()
        return seen[0]

    monkeypatch.setenv("LP_NUM_THREADS", "7")  # restored after the test, whatever happens
    monkeypatch.delenv("LP_NUM_THREADS")
    assert in_new_thread("raycast") is None  # no GL, nothing to set
    assert in_new_thread("pyrender-osmesa") == "1"
    monkeypatch.setenv("LP_NUM_THREADS", "3")
    assert in_new_thread("pyrender-egl") == "3"
    assert [a[0] for a in made] == ["raycast", "pyrender-osmesa", "pyrender-egl"]
