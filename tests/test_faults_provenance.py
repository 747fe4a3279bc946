"""Fault injection, provenance: labels are named for the judge that made them. `acbins synth`
never writes under FleX's name; the reader and `render` follow the name; files an older synth
wrote say what they are and migrate with one command."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from faults_helpers import run_main, tree
from pipeline_helpers import make_source

import acbins.store as S
from acbins.errors import SourceError
from acbins.sources.acronym import (
    legacy_synth_note,
    read_grasp_file,
    read_quality,
    source_quality,
    write_grasp_file,
)
from acbins.synth import migrate
from acbins.synth.build import judge_record, synth_folder

RENDER = ["--views", "2", "--grasps", "8", "--points", "16", "--width", "32", "--height", "32",
          "--no-progress", "--workers", "1"]


@pytest.fixture(scope="module")
def synthed(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "out"
    assert synth_folder(out, objects=2, grasps=16, seed=0).ok
    return out


def test_synth_writes_its_oracles_labels_under_oracle_with_the_judge_recorded(synthed):
    for path in sorted((synthed / "grasps").glob("*.h5")):
        with h5py.File(path) as f:
            assert "grasps/qualities/flex" not in f  # never FleX's name
            g = f["grasps/qualities/oracle"]
            assert g["object_in_gripper"].dtype == np.int64  # Acronym's i8, as flex
            assert g.attrs["judge"] == "oracle" and f.attrs["success_quality"] == "oracle"
            params = json.loads(g.attrs["parameters"])
            assert params["friction"] > 0 and params["writer"] == "acbins synth"
        gf = read_grasp_file(path)
        assert gf.quality == "oracle" and gf.judge_parameters["opening"] == pytest.approx(0.08)
        np.testing.assert_array_equal(read_quality(gf, "oracle"), gf.success)
        with pytest.raises(SourceError, match=r"has no FleX labels .* use --quality oracle"):
            read_quality(gf, "flex")  # taken for FleX's: refused, naming whose they are


def test_the_physics_judge_is_named_mujoco_with_its_parameters():
    import trimesh

    from acbins.grasps.oracle import GraspOracle

    quality, params = judge_record("physics", GraspOracle(trimesh.creation.box((0.05,) * 3)))
    assert quality == "mujoco"
    assert {"scene", "shake", "coacd", "code_version"} <= set(params)


def test_render_records_the_judge_the_files_name(synthed, tmp_path, capsys):
    assert source_quality(synthed) == "oracle"
    code, text = run_main(capsys, "render", synthed, "--out", tmp_path / "s.zarr", *RENDER)
    assert code == 0, text
    st = S.open(tmp_path / "s.zarr")
    assert st.attrs.settings.quality == "oracle"  # not "flex"
    assert st.done.all()


def test_a_file_an_older_synth_wrote_says_so_and_migrates(synthed, tmp_path, capsys):
    old = tmp_path / "old"
    (old / "meshes").mkdir(parents=True)
    for mesh in (synthed / "meshes").rglob("*.obj"):
        (old / mesh.relative_to(synthed)).parent.mkdir(parents=True, exist_ok=True)
        (old / mesh.relative_to(synthed)).write_bytes(mesh.read_bytes())
    for path in sorted((synthed / "grasps").glob("*.h5")):  # as synth wrote them before
        gf = read_grasp_file(path)
        write_grasp_file(old / "grasps" / path.name, gf.transforms, gf.success, gf.mesh_file,
                         gf.scale, object_info=gf.object_info)
    acronym = make_source(tmp_path / "acronym", categories=("Box",), n_grasps=6)  # flex, real
    before = tree(acronym)
    first = read_grasp_file(sorted((old / "grasps").glob("*.h5"))[0])
    assert first.quality == "flex"
    note = legacy_synth_note(first)
    assert note and "older acbins synth" in note and "python -m acbins.synth.migrate" in note
    assert legacy_synth_note(read_grasp_file(next((acronym / "grasps").glob("*.h5")))) is None
    assert migrate.main([str(old), "--judge", "oracle"]) == 0
    assert migrate.main([str(acronym), "--judge", "oracle"]) == 0
    assert tree(acronym) == before  # an Acronym file is never touched
    after = read_grasp_file(first.path)
    assert after.quality == "oracle" and legacy_synth_note(after) is None
    np.testing.assert_array_equal(after.success, first.success)
    assert migrate.main([str(old), "--judge", "flex"]) == 2
