"""Bad inputs among good ones: one ``acbins render`` over a folder holding every kind of broken
object next to three good built-in ones. Each broken object is recorded with its stage and a
reason that names what is wrong, the good ones complete, the exit code is 3, ``acbins stats``
lists every failure, and the store validates."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

import acbins.store as S
from acbins.cli.app import app
from acbins.sources.acronym import read_grasp_file, write_grasp_file
from acbins.store.validate import validate
from acbins.synth.build import synth_folder

ARGS = ["--views", "8", "--grasps", "50", "--points", "128", "--width", "128", "--height", "128"]
# category (the object id's prefix) -> (stage, what the recorded reason must say)
EXPECTED = {
    "Truncated": ("plan", "truncated HDF5 file"),
    "NoKey": ("plan", "missing key 'grasps/qualities/"),  # a file with no labels at all
    "NoMesh": ("plan", "mesh file does not exist"),
    "NaN": ("plan", "transforms are not finite (first at index 5)"),
    "Sheared": ("plan", "transforms are not rigid (first at index 3"),
    "ZeroScale": ("plan", "'object/scale' must be a finite number > 0, got 0.0"),
    "NegScale": ("plan", "'object/scale' must be a finite number > 0, got -1.0"),
    "NoFaces": ("render", "mesh is empty: no faces"),
    "TextObj": ("render", "mesh is empty: no faces"),
    "JunkPly": ("render", "unreadable mesh (ValueError: Not a ply file!)"),
    "Huge": ("render", "cameras are inside its bounding box"),
    "Far": ("render", "no view sees the mesh"),
}
GOOD = 3
runner = CliRunner()


def _edit(f: h5py.File, key: str, value) -> None:
    del f[key]
    f[key] = value


def bad_source(root: Path) -> Path:
    """Three good built-in objects, and one object per entry of :data:`EXPECTED`."""
    synth_folder(root, objects=GOOD, grasps=60)
    grasps = root / "grasps"
    good = sorted(grasps.glob("*.h5"))[0]
    gf = read_grasp_file(good)

    def h5(cat: str, edit=None) -> None:
        p = grasps / f"{cat}_0bad{cat.lower()}_1.0.h5"
        shutil.copy(good, p)
        if edit is not None:
            with h5py.File(p, "r+") as f:
                edit(f)

    def with_transforms(change):
        def edit(f):
            T = f["grasps/transforms"][()]
            change(T)
            _edit(f, "grasps/transforms", T)

        return edit

    def mesh_file(cat: str, name: str, data: bytes | trimesh.Trimesh) -> None:
        rel = f"meshes/{cat}/{name}"
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        if isinstance(data, bytes):
            (root / rel).write_bytes(data)
        else:
            data.export(root / rel)
        write_grasp_file(grasps / f"{cat}_0bad{cat.lower()}_1.0.h5", gf.transforms, gf.success,
                         rel, 1.0, judge="oracle")  # as synth labels its objects

    data = good.read_bytes()
    (grasps / "Truncated_0badtruncated_1.0.h5").write_bytes(data[: len(data) // 2])
    # synth names its judge (grasps/qualities/oracle); the file loses its only success labels
    h5("NoKey", lambda f: f.__delitem__("grasps/qualities/oracle/object_in_gripper"))
    h5("NoMesh", lambda f: _edit(f, "object/file", "meshes/Gone/nowhere.obj"))
    h5("NaN", with_transforms(lambda T: T.__setitem__((5, 0, 3), np.nan)))
    h5("Sheared", with_transforms(lambda T: T.__setitem__((3, slice(0, 3), 0), 2 * T[3, :3, 0])))
    h5("ZeroScale", lambda f: _edit(f, "object/scale", 0.0))
    h5("NegScale", lambda f: _edit(f, "object/scale", -1.0))
    mesh_file("NoFaces", "m.obj", b"v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\n")
    mesh_file("TextObj", "m.obj", b"this is a shopping list, not a mesh\n")
    mesh_file("JunkPly", "m.ply", bytes(range(256)) * 16)
    # 100 m: every camera (0.7-0.9 m from its centre) is inside it: object/scale forgotten
    mesh_file("Huge", "m.obj", trimesh.creation.box([100.0, 100.0, 100.0]))
    # two 1 mm cubes 1 km apart: the cameras aim between them, and each is far below a pixel
    speck = trimesh.creation.box([1e-3] * 3)
    mesh_file("Far", "m.obj", trimesh.util.concatenate([speck, speck.copy().apply_translation(
        [1000.0, 0, 0])]))
    return root


@pytest.fixture(scope="module")
def rendered(tmp_path_factory) -> tuple[Path, dict]:
    tmp = tmp_path_factory.mktemp("bad")
    src = bad_source(tmp / "src")
    out = tmp / "s.zarr"
    r = runner.invoke(app, ["render", str(src), "--out", str(out), *ARGS, "--workers", "2",
                            "--json"])
    assert r.exit_code == 3, r.output
    return out, json.loads(r.stdout)


def test_each_bad_input_is_recorded_with_its_stage_and_reason(rendered):
    out, summary = rendered
    assert summary["objects"] == GOOD + len(EXPECTED)
    assert summary["done"] == GOOD and summary["exit_code"] == 3
    failed = {f["id"].split("_")[0]: f for f in summary["failed"]}
    assert set(failed) == set(EXPECTED)
    for cat, (stage, reason) in EXPECTED.items():
        assert failed[cat]["stage"] == stage, (cat, failed[cat])
        assert reason in failed[cat]["error"], (cat, failed[cat]["error"])
    # the store holds the same, and the good objects are complete
    st = S.open(out)
    recs = st.failures
    assert {st.objects.id[i].split("_")[0]: (r.stage, r.message) for i, r in recs.items()}.keys() \
        == set(EXPECTED)
    for i, r in recs.items():
        stage, reason = EXPECTED[st.objects.id[i].split("_")[0]]
        assert r.stage == stage and reason in f"{r.error_type}: {r.message}"
    good = np.flatnonzero(st.done)
    assert len(good) == GOOD and all((st.views(int(i)).n_points > 0).all() for i in good)
    assert validate(out) == []


def test_stats_lists_every_failed_object_with_its_reason(rendered):
    out, _ = rendered
    r = runner.invoke(app, ["stats", str(out)])
    assert r.exit_code == 0, r.output
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("failed ")]
    assert len(lines) == len(EXPECTED)
    ids = [str(x) for x in S.open(out).objects.id]
    for cat, (stage, reason) in EXPECTED.items():
        (line,) = [ln for ln in lines if f" {cat}_" in ln]
        oid = next(i for i in ids if i.startswith(f"{cat}_"))
        assert f"{oid}: {stage}: " in line and reason in line, line
    assert f"{GOOD + len(EXPECTED)}" in r.stdout  # the objects table counts them all
    s = json.loads(runner.invoke(app, ["stats", str(out), "--json"]).stdout)["objects"]
    assert (s["done"], s["failed"], s["pending"]) == (GOOD, len(EXPECTED), 0)
