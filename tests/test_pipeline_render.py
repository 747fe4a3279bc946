"""The render pipeline end to end on a real local Dask cluster (one module-scoped cluster of two
processes, plus one single-worker run and one in-process cluster)."""

from pathlib import Path

import numpy as np
import pytest
import trimesh
import zarr
from pipeline_helpers import make_source
from zarr.storage import LocalStore

import acbins.store as S
from acbins import se3
from acbins.errors import EXIT_FAILED, EXIT_OK
from acbins.pipeline import engine
from acbins.pipeline import render as render_mod
from acbins.pipeline.render import run_render
from acbins.sources.acronym import load_mesh, read_grasp_file
from acbins.store import StoreLocked, StoreMismatch, store_lock

SETTINGS = dict(views=5, grasps=40, points=96, width=80, height=80, backend="raycast", seed=3)
ARRAYS = (
    "objects/id", "objects/category", "objects/mesh_sha256", "objects/split", "objects/scale",
    "grasps/pose", "grasps/success", "grasps/source_index",
    "views/camera_pose", "views/points", "views/n_points", "views/grasps",
)


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    return make_source(tmp_path_factory.mktemp("src") / "src", n_grasps=30)


@pytest.fixture(scope="module")
def reference(client, source, tmp_path_factory) -> Path:
    """An uninterrupted run on two workers."""
    out = tmp_path_factory.mktemp("ref") / "ref.zarr"
    summary = run_render(source, out, SETTINGS, client=client)
    assert summary.exit_code == EXIT_OK and summary.done == 3
    return out


def arrays(path: Path) -> dict[str, np.ndarray]:
    store = LocalStore(path, read_only=True)
    return {n: zarr.open_array(store, path=n, mode="r")[:] for n in ARRAYS}


def assert_same_arrays(a: Path, b: Path) -> None:
    x, y = arrays(a), arrays(b)
    for name in ARRAYS:
        assert x[name].dtype == y[name].dtype, name
        assert np.array_equal(x[name], y[name]), name


def _worker_env() -> dict:
    import os

    names = (*engine.THREAD_ENV, *engine.UNSET_ENV)
    return {k: os.environ.get(k) for k in names}


def test_local_workers_have_one_thread_and_glibcs_adaptive_malloc(client):
    # distributed's nanny sets MALLOC_TRIM_THRESHOLD_ by default; our local workers drop it
    for env in client.run(_worker_env).values():
        assert all(env[k] == "1" for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")), env
        assert all(env[k] is None for k in engine.UNSET_ENV), env


def test_stored_views_are_correct(reference, source):
    st = S.open(reference)
    assert st.done.all() and st.failures == {}
    files = sorted((source / "grasps").glob("*.h5"))
    for i, f in enumerate(files):
        gf = read_grasp_file(f)
        mesh = load_mesh(gf)
        v = st.views(i)
        g = st.grasps(i)
        assert (v.n_points > 0).all()
        for k in range(st.n_views):
            n = v.n_points[k]
            p_cam = v.points[k, :n].astype(np.float64)
            assert (p_cam[:, 2] > 0).all()
            assert not v.points[k, n:].any()  # padding is zero
            pose = v.camera_pose[k].astype(np.float64)
            p_obj = se3.transform_points(pose, p_cam)
            _, dist, tri = trimesh.proximity.closest_point(mesh, p_obj)
            assert dist.max() < 1e-3
            facing = np.einsum("ij,ij->i", mesh.face_normals[tri], pose[:3, 3] - p_obj)
            assert (facing > 0).mean() > 0.98
        # views/grasps == inv(camera_pose) @ grasps/pose, to float32 precision
        want = se3.inverse(v.camera_pose.astype(np.float64))[:, None] @ g.pose.astype(
            np.float64
        )[None]
        assert np.abs(se3.pose_from_7(v.grasps7) - want).max() < 1e-5
        # a subset of the file's grasps with their labels
        idx = zarr.open_array(LocalStore(reference, read_only=True), path="grasps/source_index")[i]
        # 30 grasps in the file, 40 stored: all of them, then repeats
        assert sorted(set(idx.tolist())) == list(range(gf.n_grasps)) and len(idx) == st.n_grasps
        assert np.array_equal(g.pose, gf.transforms[idx].astype(np.float32))
        assert np.array_equal(g.success, gf.success[idx])


def test_one_worker_and_an_existing_cluster_give_identical_arrays(
    reference, source, client, tmp_path
):
    one = tmp_path / "one.zarr"
    summary = run_render(source, one, SETTINGS, workers=1)
    assert summary.workers == 1 and summary.done == 3
    assert_same_arrays(reference, one)
    via = tmp_path / "scheduler.zarr"
    summary = run_render(source, via, SETTINGS, scheduler=client.scheduler.address)
    assert summary.workers == 2 and summary.done == 3
    assert_same_arrays(reference, via)


def test_limit_then_resume_equals_an_uninterrupted_run(reference, source, client, tmp_path):
    out = tmp_path / "s.zarr"
    first = run_render(source, out, SETTINGS, client=client, limit=1)
    assert (first.done, first.pending, first.skipped) == (1, 2, 0)
    assert S.open(out).done.tolist() == [True, False, False]
    second = run_render(source, out, SETTINGS, client=client)
    assert (second.done, second.pending, second.skipped) == (2, 0, 1)
    third = run_render(source, out, SETTINGS, client=client)
    assert (third.done, third.skipped, third.views) == (0, 3, 0)
    assert_same_arrays(reference, out)


def test_a_task_that_raises_is_recorded_and_a_resume_equals_an_uninterrupted_run(
    reference, source, tmp_path, monkeypatch
):
    from distributed import Client, LocalCluster

    seeds = {}
    real = render_mod.render_object

    def flaky(mesh, settings, seed, renderer):
        if not seeds:
            seeds[seed] = True
        if seed in seeds:
            raise RuntimeError("injected failure")
        return real(mesh, settings, seed, renderer)

    out = tmp_path / "s.zarr"
    # workers are threads of this process, so the patched stage is the one they run
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0")
        as cluster,
        Client(cluster) as c,
    ):
        monkeypatch.setattr(render_mod, "render_object", flaky)
        first = run_render(source, out, SETTINGS, client=c)
        assert first.exit_code == EXIT_FAILED and first.done == 2
        (f,) = first.failed
        assert f.stage == "render" and "injected failure" in f.error
        rec = S.open(out).failures[f.index]
        assert rec.stage == "render" and rec.error_type == "RuntimeError"
        monkeypatch.setattr(render_mod, "render_object", real)
        second = run_render(source, out, SETTINGS, client=c)
    assert second.exit_code == EXIT_OK and (second.done, second.skipped) == (1, 2)
    assert S.open(out).failures == {}
    assert_same_arrays(reference, out)


def test_failing_objects_are_recorded_and_the_others_go_on(client, tmp_path):
    src = make_source(tmp_path / "src", ("Box", "Tiny", "Ball"), n_grasps=12)
    (src / "grasps" / "Can_00badfile_0.5.h5").write_bytes(b"\x89HDF garbage")
    empty = next((src / "meshes" / "Ball").glob("*.obj"))
    empty.write_text("# no faces\n")
    out = tmp_path / "s.zarr"
    summary = run_render(src, out, SETTINGS, client=client)
    assert summary.exit_code == EXIT_FAILED and summary.done == 1
    by_cat = {f.id.split("_")[0]: f for f in summary.failed}
    assert set(by_cat) == {"Tiny", "Can", "Ball"}
    assert by_cat["Can"].stage == "plan" and "HDF5" in by_cat["Can"].error
    assert by_cat["Tiny"].stage == "render" and "no view sees the mesh" in by_cat["Tiny"].error
    assert by_cat["Ball"].stage == "render"
    st = S.open(out)
    assert {i: r.stage for i, r in st.failures.items()} == {
        f.index: f.stage for f in summary.failed
    }
    assert st.done.sum() == 1
    again = run_render(src, out, SETTINGS, client=client)  # failures are retried, done skipped
    assert again.skipped == 1 and len(again.failed) == 3 and again.done == 0


def test_other_settings_are_refused_by_name_and_overwrite_starts_again(reference, source, client):
    with pytest.raises(StoreMismatch, match=r"settings\.views"):
        run_render(source, reference, {**SETTINGS, "views": 6}, client=client)
    with pytest.raises(StoreMismatch, match=r"settings\.seed"):
        run_render(source, reference, {**SETTINGS, "seed": 4}, client=client)
    assert S.open(reference).done.all()  # untouched


def test_overwrite_replaces_the_store(source, client, tmp_path):
    out = tmp_path / "s.zarr"
    run_render(source, out, {**SETTINGS, "views": 2}, client=client, limit=1)
    summary = run_render(source, out, SETTINGS, client=client, overwrite=True)
    assert summary.done == 3 and summary.skipped == 0
    assert S.open(out).n_views == SETTINGS["views"]


def test_a_second_run_on_a_store_in_use_is_refused(source, tmp_path):
    out = tmp_path / "s.zarr"
    with store_lock(out), pytest.raises(StoreLocked, match="in use"):
        run_render(source, out, SETTINGS, workers=1)


def test_each_worker_reuses_one_renderer(source, client, tmp_path):
    run_render(source, tmp_path / "a.zarr", SETTINGS, client=client)
    before = client.run(engine.renderers_made)
    seen: list[tuple[int, int, str]] = []
    summary = run_render(source, tmp_path / "b.zarr", SETTINGS, client=client,
                         progress=lambda d, t, note: seen.append((d, t, note)))  # fmt: skip
    assert summary.done == 3 and summary.views_per_s > 0
    assert [(d, t) for d, t, _ in seen] == [(1, 3), (2, 3), (3, 3)]
    assert all(note.endswith("views/s") for _, _, note in seen)
    assert client.run(engine.renderers_made) == before
    assert set(summary.peak_rss_mb) and all(0 < m < 2048 for m in summary.peak_rss_mb.values())
    for stage in ("load", "render", "transform", "write", "plan", "compute"):
        assert summary.timings[stage] > 0


def test_the_acronym_mug_renders_end_to_end(acronym_sample, acronym_sample_file, client, tmp_path):
    out = tmp_path / "mug.zarr"
    settings = {**SETTINGS, "grasps": 60}
    summary = run_render(acronym_sample, out, settings, client=client)
    assert summary.exit_code == EXIT_OK and summary.done == 1
    st = S.open(out)
    gf = read_grasp_file(acronym_sample_file)
    g = st.grasps(0)
    file_poses = gf.transforms.astype(np.float32).reshape(-1, 16)
    for pose, ok in zip(g.pose.reshape(-1, 16), g.success, strict=True):
        rows = np.flatnonzero((file_poses == pose).all(axis=1))
        assert rows.size >= 1 and gf.success[rows[0]] == ok
    idx = zarr.open_array(LocalStore(out, read_only=True), path="grasps/source_index")[0]
    assert len(np.unique(idx)) == 60 and (st.views(0).n_points > 0).all()
    assert st.objects.id[0] == gf.id and st.objects.scale[0] == gf.scale


@pytest.mark.gl
def test_pyrender_egl_workers_render_the_same_cameras_onto_the_surface(
    reference, source, client, tmp_path
):
    out = tmp_path / "egl.zarr"
    summary = run_render(source, out, {**SETTINGS, "backend": "pyrender-egl"}, client=client)
    if summary.failed and "GLUnavailableError" in summary.failed[0].error:
        pytest.skip(f"no EGL here: {summary.failed[0].error}")
    assert summary.exit_code == EXIT_OK, summary.failed
    a, b = arrays(reference), arrays(out)
    for name in ("views/camera_pose", "views/grasps", "grasps/pose", "grasps/source_index"):
        assert np.array_equal(a[name], b[name]), name  # only the depth differs by backend
    st = S.open(out)
    for i, f in enumerate(sorted((source / "grasps").glob("*.h5"))):
        mesh = load_mesh(read_grasp_file(f))
        v = st.views(i)
        assert np.abs(v.n_points.astype(int) - a["views/n_points"][i * 5 : i * 5 + 5]).max() <= 3
        for k in range(st.n_views):
            p = se3.transform_points(
                v.camera_pose[k].astype(np.float64), v.points[k, : v.n_points[k]].astype(np.float64)
            )
            assert trimesh.proximity.closest_point(mesh, p)[1].max() < 1e-3
