"""Fault injection, inputs: cameras inside the object, distances no camera can use, NaN
vertices, a folder posing as a grasp file, and sources that point outside themselves.

Each case is a small Acronym-style folder built here (one or two meshes and grasp files) run
through the real ``run_render`` / ``acbins`` command; a good object beside each bad one shows
that the others go on.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import trimesh
from faults_helpers import one_line, run_main, tree
from pipeline_helpers import make_source, random_grasps

import acbins.store as S
from acbins.errors import SourceError
from acbins.pipeline import stages
from acbins.pipeline.engine import worker_renderer
from acbins.pipeline.render import DistanceError, run_render
from acbins.render.cameras import camera_poses_for_mesh, cameras_inside
from acbins.sources.acronym import load_mesh, read_grasp_file, write_grasp_file
from acbins.store.validate import validate
from acbins.synth.build import synth_folder

SMALL = dict(views=12, grasps=10, points=32, width=48, height=48, backend="raycast", seed=1)


def add_object(root: Path, cat: str, mesh: trimesh.Trimesh | bytes, *, mesh_file: str | None = None,
               n: int = 12) -> Path:
    """Write ``root/meshes/<cat>/m.obj`` (unless ``mesh_file`` names another path to record)
    and ``root/grasps/<cat>_0<cat>_1.0.h5``; metres, scale 1."""
    rel = f"meshes/{cat}/m.obj"
    p = root / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(mesh, bytes):
        p.write_bytes(mesh)
        centre = np.zeros(3)
    else:
        mesh.export(p)
        centre = mesh.bounds.mean(axis=0)
    T = random_grasps(np.random.default_rng(0), n, centre)
    g = root / "grasps" / f"{cat}_0{cat.lower()}_1.0.h5"
    write_grasp_file(g, T, np.arange(n) % 2 == 0, rel if mesh_file is None else mesh_file, 1.0)
    return g


def _by_id(summary) -> dict[str, str]:
    return {f.id.split("_")[0]: f.error for f in summary.failed}


# --- cameras inside the object -------------------------------------------------------------------
def test_cameras_inside_tells_the_solid_from_the_outside():
    box = trimesh.creation.box([0.2, 0.2, 0.02])
    eyes = np.array([[0, 0, 0], [0.05, 0, 0.005], [0, 0, 0.05], [0.5, 0, 0], [0.099, 0.099, 0]])
    assert cameras_inside(box, eyes).tolist() == [True, True, False, False, True]


def test_cameras_that_fall_inside_are_drawn_again_and_never_make_a_view(tmp_path, client):
    # a 20 x 20 x 2 cm slab at 5 cm: about a fifth of all directions are inside its solid
    src = tmp_path / "src"
    slab = trimesh.creation.box([0.2, 0.2, 0.02])
    add_object(src, "Slab", slab)
    poses = camera_poses_for_mesh(slab, 40, 7, (0.05, 0.05))
    assert cameras_inside(slab, poses[:, :3, 3]).sum() >= 3  # the fault is really there
    out = tmp_path / "s.zarr"
    s = run_render(src, out, {**SMALL, "distance": (0.05, 0.05)}, client=client)
    assert s.done == 1 and s.failed == [], s.failed
    cams = S.open(out).views(0).camera_pose
    assert not cameras_inside(slab, cams[:, :3, 3].astype(np.float64)).any()
    assert validate(out) == []


def test_cameras_that_stay_inside_fail_the_object_with_the_reason(tmp_path, client):
    src = tmp_path / "src"
    add_object(src, "Thick", trimesh.creation.box([0.2, 0.2, 0.09]))  # 90% inside at 5 cm
    make_source(src, categories=("Box",))  # a good one beside it
    s = run_render(src, tmp_path / "s.zarr", {**SMALL, "distance": (0.05, 0.05)}, client=client)
    err = _by_id(s)
    assert set(err) == {"Thick"} and s.done == 1, err
    assert "cameras stay inside the mesh after 10 re-draws" in err["Thick"]


def test_validate_catches_a_camera_inside_the_object(tmp_path, monkeypatch):
    src = tmp_path / "src"
    slab = trimesh.creation.box([0.2, 0.2, 0.02])
    g = add_object(src, "Slab", slab)
    settings = S.RenderSettings(**{**SMALL, "distance": (0.05, 0.05)})
    # a writer without the re-draw (as acbins before issue 16): render in this process
    monkeypatch.setattr(stages, "cameras_inside", lambda mesh, eyes: np.zeros(len(eyes), bool))
    gf = read_grasp_file(g)
    renderer = worker_renderer(settings.backend, settings.width, settings.height)
    views = stages.render_object(load_mesh(gf), settings, 7, renderer)
    grasps = stages.transform_grasps(gf.transforms, gf.success, views.camera_pose, 10, 7)
    monkeypatch.undo()
    out = tmp_path / "s.zarr"
    source = {"path": str(src), "n_files": 1, "content_sha256": "0" * 64}
    S.create_store(out, settings=settings, objects=[(gf.id, "Slab", "0" * 64, "train", 1.0)],
                   source=source)
    S.write_object(out, 0, S.ObjectData(
        pose=grasps.pose, success=grasps.success, camera_pose=views.camera_pose,
        points=views.points, n_points=views.n_points, grasps7=grasps.grasps7,
    ))  # fmt: skip
    inside = cameras_inside(slab, views.camera_pose[:, :3, 3].astype(np.float64))
    assert inside.any()
    defects = [d for d in validate(out) if "inside the object's mesh" in d.what]
    assert len(defects) == 1 and f"{int(inside.sum())} of 12 cameras" in defects[0].what
    assert not [d for d in validate(out, meshes=False) if "inside" in d.what]


def test_a_distance_inside_every_object_is_refused_up_front(tmp_path, capsys, client):
    src = make_source(tmp_path / "src")  # 4-10 cm objects: 1.5 cm is inside all of them
    out = tmp_path / "s.zarr"
    before = tree(src)
    with pytest.raises(DistanceError, match="puts every camera inside the objects"):
        run_render(src, out, {**SMALL, "distance": (0.001, 0.015)}, client=client)
    assert not out.exists() and tree(src) == before  # nothing was made or touched
    code, text = run_main(capsys, "render", src, "--out", out, "--distance", "0.01", "0.01",
                          "--workers", "1", "--no-progress")
    assert code == 2 and "choose a larger distance" in text and one_line(text), text


# --- meshes and grasp files ---------------------------------------------------------------------
def test_a_nan_vertex_is_refused_with_the_reason_not_repaired(tmp_path, client):
    src = tmp_path / "src"
    obj = trimesh.creation.box([0.05] * 3).export(file_type="obj").replace(
        "v ", "v nan 0 0\nv ", 1).encode()
    add_object(src, "Nan", obj)
    make_source(src, categories=("Box",))
    s = run_render(src, tmp_path / "s.zarr", SMALL, client=client)
    err = _by_id(s)
    assert set(err) == {"Nan"} and "vertices that are not finite numbers" in err["Nan"], err
    meshes = tmp_path / "mine" / "Cube"
    meshes.mkdir(parents=True)
    (meshes / "nan.obj").write_bytes(obj)
    rep = synth_folder(tmp_path / "synth", meshes=tmp_path / "mine", grasps=8)
    assert len(rep.failures) == 1 and "not finite numbers" in rep.failures[0].error


def test_a_folder_named_like_a_grasp_file_is_a_recorded_failure(tmp_path, client):
    src = make_source(tmp_path / "src", categories=("Box",))
    (src / "grasps" / "Mug_0folder_1.0.h5").mkdir()
    os.symlink(src / "nowhere.h5", src / "grasps" / "Can_0broken_1.0.h5")
    s = run_render(src, tmp_path / "s.zarr", SMALL, client=client)
    err = _by_id(s)
    assert "is a folder, not a grasp file" in err["Mug"], err
    assert "broken link" in err["Can"] and s.done == 1


@pytest.mark.parametrize("how", ["absolute", "dotdot", "symlink", "symlinked folder"])
def test_a_mesh_outside_the_source_is_refused_unless_allowed(tmp_path, client, how):
    src = tmp_path / "src"
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    trimesh.creation.box([0.05] * 3).export(outside / "secret.obj")
    if how == "absolute":
        mesh_file = str(outside / "secret.obj")
    elif how == "dotdot":
        mesh_file = "../elsewhere/secret.obj"
    else:
        (src / "meshes").mkdir(parents=True)
        if how == "symlink":
            os.symlink(outside / "secret.obj", src / "meshes" / "m.obj")
            mesh_file = "meshes/m.obj"
        else:
            os.symlink(outside, src / "meshes" / "Linked")
            mesh_file = "meshes/Linked/secret.obj"
    g = add_object(src, "Out", trimesh.creation.box([0.05] * 3), mesh_file=mesh_file)
    with pytest.raises(SourceError, match="outside the source folder") as e:
        read_grasp_file(g)
    assert str(g) in str(e.value)
    make_source(src, categories=("Box",))
    out = tmp_path / "s.zarr"
    s = run_render(src, out, SMALL, client=client)
    assert "outside the source folder" in _by_id(s)["Out"] and s.done == 1
    table = S.open(out).objects
    assert table.mesh_sha256[table.index(read_grasp_file(g, allow_outside=True).id)] == ""
    s = run_render(src, out, SMALL, client=client, overwrite=True, allow_outside_source=True)
    assert s.failed == [] and s.done == 2


def test_object_file_as_a_number_says_so(tmp_path):
    import h5py

    g = add_object(tmp_path / "src", "Num", trimesh.creation.box([0.05] * 3))
    with h5py.File(g, "r+") as f:
        del f["object/file"]
        f["object/file"] = 42
    with pytest.raises(SourceError, match=r"must be the mesh's path as text, got int 42$"):
        read_grasp_file(g)


# --- the local cluster is not on the network ---------------------------------------------------
def test_the_local_clusters_scheduler_and_dashboard_listen_on_loopback_only(monkeypatch):
    from acbins.pipeline import engine

    monkeypatch.delenv(engine.DASHBOARD_ENV, raising=False)
    assert engine.dashboard_address() == "127.0.0.1:0"
    monkeypatch.setenv(engine.DASHBOARD_ENV, "0.0.0.0:8787")
    assert engine.dashboard_address() == "0.0.0.0:8787"  # the option to expose it
    monkeypatch.delenv(engine.DASHBOARD_ENV)
    with engine.local_cluster(1) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        http = cluster.scheduler.http_server
        hosts = {s.getsockname()[0] for s in http._sockets.values()}
        assert hosts == {"127.0.0.1"}, hosts

