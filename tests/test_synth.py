"""`acbins synth`: Acronym-style folders from built-in and user meshes, deterministic, with
per-object failures, read back by the Acronym reader; and the typer command."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

from acbins.cli.app import app
from acbins.grasps.oracle import GraspOracle
from acbins.sources.acronym import load_mesh, read_grasp_file
from acbins.sources.folder import list_grasp_files
from acbins.synth import build
from acbins.synth.build import Failure, ObjectReport, synth_folder
from acbins.synth.shapes import CATEGORIES


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def small_run(tmp_path_factory) -> tuple[Path, build.SynthReport]:
    out = tmp_path_factory.mktemp("synth") / "out"
    return out, synth_folder(out, objects=4, seed=3, grasps=150)


def test_same_seed_gives_byte_identical_files(tmp_path, small_run):
    out, _ = small_run
    again = synth_folder(tmp_path / "again", objects=4, seed=3, grasps=150)
    assert again.ok
    a, b = _files(out), _files(tmp_path / "again")
    assert sorted(a) == sorted(b) and len(a) == 8  # 4 grasp files, 4 meshes
    for name in a:
        assert a[name] == b[name], name
    other = synth_folder(tmp_path / "other", objects=4, seed=4, grasps=150)
    assert other.ok and not set(_files(tmp_path / "other")) & set(a)


def test_another_process_writes_the_same_bytes(tmp_path):
    """Nothing in the files depends on the process (hash seeds, import order, caches)."""
    code = (
        "import sys; from acbins.synth.build import synth_folder; "
        "synth_folder(sys.argv[1], objects=2, seed=9, grasps=50)"
    )
    subprocess.run([sys.executable, "-c", code, str(tmp_path / "p")], check=True)
    synth_folder(tmp_path / "here", objects=2, seed=9, grasps=50)
    assert _files(tmp_path / "p") == _files(tmp_path / "here")


def test_folder_reads_like_acronym(small_run):
    out, report = small_run
    assert report.ok and len(report.objects) == 4
    files = list_grasp_files(out)
    assert [f.stem for f in files] == sorted(o.id for o in report.objects)
    for o in report.objects:
        gf = read_grasp_file(out / "grasps" / f"{o.id}.h5")
        category, digest, scale = o.id.split("_")
        assert category == gf.category == o.category
        assert len(digest) == 32 and int(digest, 16) >= 0
        assert scale == "1.0" and gf.scale == 1.0
        assert gf.mesh_file == f"meshes/{category}/{digest}.obj" and gf.mesh_path.is_file()
        assert gf.n_grasps == o.n_grasps == 150
        assert gf.success.mean() == pytest.approx(o.success_fraction)
        # the labels are the oracle's on exactly the mesh the pipeline loads
        mesh = load_mesh(gf)
        np.testing.assert_array_equal(GraspOracle(mesh).label(gf.transforms), gf.success)
        info = gf.object_info
        assert info["density"] == 150.0
        assert info["mass"] == pytest.approx(info["volume"] * 150.0)
        assert info["volume"] == pytest.approx(mesh.volume)
        np.testing.assert_allclose(info["com"], mesh.center_mass, atol=1e-9)
        assert np.shape(info["inertia"]) == (3, 3)
        assert gf.gripper["type"] == "panda"


def test_report_fields_and_progress(tmp_path):
    seen: list[tuple[int, int, object]] = []
    report = synth_folder(
        tmp_path / "o", objects=2, seed=0, grasps=100, progress=lambda *a: seen.append(a)
    )
    assert [(d, t) for d, t, _ in seen] == [(1, 2), (2, 2)]
    assert all(isinstance(item, ObjectReport) for *_, item in seen)
    o = report.objects[0]
    assert o.category == CATEGORIES[0] and o.source == "builtin:0" and o.watertight
    assert o.seconds > 0 and 0.0 < o.success_fraction < 1.0
    assert set(o.by_kind) == {"antipodal", "perturbed", "random"}
    # screened antipodal grasps mostly succeed, random poses mostly fail
    assert o.by_kind["antipodal"] > 0.5 > o.by_kind["random"]
    d = report.as_dict()
    assert d["objects"][0]["id"] == o.id and d["failures"] == []


def test_default_grasp_count_and_success_band(tmp_path):
    report = synth_folder(tmp_path / "o", objects=1, seed=0)
    assert report.objects[0].n_grasps == 2000
    assert 0.4 <= report.objects[0].success_fraction <= 0.8


def test_user_meshes_with_a_failure_and_a_scale(tmp_path):
    meshes = tmp_path / "meshes"
    (meshes / "coffee_mug").mkdir(parents=True)
    # millimetres: a 40 x 60 x 100 mm box, and a 30 mm ball at the top level
    trimesh.creation.box(extents=[40.0, 60.0, 100.0]).export(meshes / "coffee_mug" / "a.stl")
    trimesh.creation.icosphere(2, radius=15.0).export(meshes / "rubber_ball.ply")
    (meshes / "broken.obj").write_text("v 0 0 0\nf 1 2 3 garbage\n")
    (meshes / "notes.txt").write_text("not a mesh")
    seen = []
    report = synth_folder(
        tmp_path / "out", meshes=meshes, scale=0.001, grasps=100,
        progress=lambda d, t, item: seen.append(item),
    )
    assert len(seen) == 3
    assert [f.object for f in report.failures] == [str(meshes / "broken.obj")]
    assert isinstance(report.failures[0], Failure) and "broken.obj" in report.failures[0].error
    assert sorted(o.category for o in report.objects) == ["CoffeeMug", "RubberBall"]
    for o in report.objects:
        assert o.id.endswith("_0.001")
        gf = read_grasp_file(tmp_path / "out" / "grasps" / f"{o.id}.h5")
        assert gf.scale == 0.001
        mesh = load_mesh(gf)  # in metres after the scale
        assert 0.02 < mesh.extents.max() < 0.11
        assert gf.success.any()


def test_duplicate_user_meshes_are_reported(tmp_path):
    meshes = tmp_path / "meshes" / "Box"
    meshes.mkdir(parents=True)
    box = trimesh.creation.box(extents=[0.04, 0.05, 0.06])
    box.export(meshes / "a.stl")
    box.export(meshes / "b.stl")
    report = synth_folder(tmp_path / "out", meshes=meshes.parent, grasps=50)
    assert len(report.objects) == 1 and len(report.failures) == 1
    assert "same mesh" in report.failures[0].error


def test_existing_output_needs_overwrite(tmp_path):
    out = tmp_path / "out"
    synth_folder(out, objects=2, seed=0, grasps=50)
    (out / "keep.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="overwrite"):
        synth_folder(out, objects=1, seed=0, grasps=50)
    report = synth_folder(out, objects=1, seed=1, grasps=50, overwrite=True)
    # stale files of the first run are gone; what else the user had in OUT is kept
    assert [p.stem for p in list_grasp_files(out)] == [report.objects[0].id]
    assert len(list((out / "meshes").rglob("*.obj"))) == 1
    assert (out / "keep.txt").read_text() == "mine"


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="grasps"):
        synth_folder(tmp_path / "a", grasps=0)
    with pytest.raises(ValueError, match="scale"):
        synth_folder(tmp_path / "a", scale=-1.0)
    (tmp_path / "empty").mkdir()
    with pytest.raises(build.SourceError, match="no mesh files"):
        synth_folder(tmp_path / "a", meshes=tmp_path / "empty")


def test_category_names():
    assert build.category_name("coffee_mug") == "CoffeeMug"
    assert build.category_name("Mug") == "Mug"
    assert build.category_name("my mug-2") == "MyMug2"
    assert build.category_name("___") == "Object"


def test_obj_bytes_are_stable_and_round_trip(tmp_path):
    mesh = trimesh.creation.icosphere(2, radius=0.03)
    data = build.obj_bytes(mesh)
    assert data == build.obj_bytes(mesh.copy())
    assert data.startswith(b"# acbins synth\n")
    path = tmp_path / "m.obj"
    path.write_bytes(data)
    back = trimesh.load(path, force="mesh", process=True)
    np.testing.assert_allclose(back.vertices, mesh.vertices, atol=1e-8)
    assert back.is_watertight


# --- the command -----------------------------------------------------------------------------


def test_cli_writes_and_summarises(tmp_path):
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app,
        ["synth", str(out), "--objects", "2", "--seed", "1", "--grasps", "60"],
        env={"COLUMNS": "300"},
    )
    assert result.exit_code == 0, result.output
    assert len(list_grasp_files(out)) == 2
    assert "2 objects written" in result.output
    assert f"next: acbins render {out} --out {out}.zarr" in result.output
    for f in list_grasp_files(out):
        assert f.stem in result.output  # whole ids, not cut short
    # a second run into the same folder is refused without --overwrite
    again = CliRunner().invoke(app, ["synth", str(out), "--objects", "1", "--grasps", "10"])
    assert again.exit_code == 2 and "overwrite" in again.output


def test_cli_exit_code_1_when_an_object_fails(tmp_path):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box(extents=[0.04, 0.05, 0.06]).export(meshes / "good.stl")
    (meshes / "bad.ply").write_bytes(b"ply\nnonsense")
    result = CliRunner().invoke(
        app,
        ["synth", str(tmp_path / "out"), "--meshes", str(meshes), "--grasps", "40"],
        env={"COLUMNS": "300"},
    )
    assert result.exit_code == 1, result.output
    assert "1 failed" in result.output and "bad.ply" in result.output
    assert len(list_grasp_files(tmp_path / "out")) == 1


def test_cli_help_documents_the_exit_codes():
    result = CliRunner().invoke(app, ["synth", "--help"])
    assert result.exit_code == 0
    assert "--meshes" in result.output and "--overwrite" in result.output
    assert "some objects failed" in " ".join(result.output.split())


def test_fifty_objects_seed_0_cover_ten_categories(tmp_path):
    report = synth_folder(tmp_path / "o", objects=50, seed=0, grasps=40)
    assert report.ok and len(report.objects) == 50
    categories = {f.stem.split("_")[0] for f in list_grasp_files(tmp_path / "o")}
    assert len(categories) >= 10


@pytest.mark.slow
def test_fifty_objects_land_in_acronyms_success_band(tmp_path):
    """Acronym-like 40-80% success per object with the default mix and 2000 grasps."""
    report = synth_folder(tmp_path / "o", objects=50, seed=0)
    f = report.success_fractions
    assert report.ok and len(f) == 50
    assert ((f >= 0.4) & (f <= 0.8)).mean() >= 0.9
    assert 0.5 <= np.median(f) <= 0.75
