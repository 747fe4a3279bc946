"""`acbins relabel`: new labels beside FleX's in a new folder; source untouched; resume."""

from __future__ import annotations

import hashlib
import os

import h5py
import numpy as np
import pytest
import trimesh

from acbins.conventions import FINGERTIP_OFFSET
from acbins.pipeline.relabel import (
    RelabelRefused,
    RelabelSettings,
    RelabelTask,
    done_ids,
    relabel_object,
    run_relabel,
)
from acbins.sources.acronym import write_grasp_file


def _grasp(centre):
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # approach along -z, closing along x
    T[:3, 3] = np.asarray(centre, float) + np.array([0.0, 0.0, FINGERTIP_OFFSET])
    return T


@pytest.fixture
def source(tmp_path):
    root = tmp_path / "src"
    (root / "meshes" / "Box").mkdir(parents=True)
    trimesh.creation.box((0.04, 0.04, 0.04)).export(root / "meshes" / "Box" / "b.obj")
    poses = np.stack([_grasp((0, 0, 0)), _grasp((0, 0, 0.3))])
    flex = {"object_motion_during_shaking_linear": np.array([0.001, 0.2])}
    write_grasp_file(root / "grasps" / "Box_b_1.0.h5", poses, np.array([True, False]),
                     "meshes/Box/b.obj", 1.0, qualities=flex,
                     object_info={"density": 150.0, "friction": 1.0})
    write_grasp_file(root / "grasps" / "Gone_x_1.0.h5", poses[:1], np.array([True]),
                     "meshes/Gone/x.obj", 1.0)
    return root


def _digests(folder):
    return {p.relative_to(folder): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_relabel_writes_new_quality_beside_flex_and_links_meshes(source, tmp_path, client):
    before = _digests(source)
    out = tmp_path / "out"
    s = run_relabel(source, out, client=client, cache_dir=tmp_path / "cache")
    assert (s.objects, s.done, len(s.failed)) == (2, 1, 1)
    assert s.failed[0]["id"] == "Gone_x_1.0" and s.failed[0]["stage"] == "read"
    assert s.exit_code == 3
    assert _digests(source) == before  # the source is only read
    with h5py.File(out / "grasps" / "Box_b_1.0.h5") as f, \
            h5py.File(source / "grasps" / "Box_b_1.0.h5") as g:
        for key in ("grasps/qualities/flex/object_in_gripper", "grasps/transforms",
                    "grasps/qualities/flex/object_motion_during_shaking_linear"):
            np.testing.assert_array_equal(f[key][()], g[key][()])
        mj = f["grasps/qualities/mujoco"]
        assert mj["object_in_gripper"].dtype == np.int8
        assert mj["object_in_gripper"][()].tolist() == [1, 0]
        assert mj["reason"][()].tolist() == [0, 0]
        assert np.isfinite(mj["object_motion_during_closing_linear"][()]).all()
    mesh_out = out / "meshes" / "Box" / "b.obj"
    assert mesh_out.is_symlink() or os.path.samefile(mesh_out, source / "meshes/Box/b.obj")
    assert done_ids(out) == {"Box_b_1.0"}
    # resume: only the failed object is tried again; other settings are refused
    again = run_relabel(source, out, client=client, cache_dir=tmp_path / "cache")
    assert (again.skipped, again.done, len(again.failed)) == (1, 0, 1)
    with pytest.raises(RelabelRefused, match="other settings"):
        run_relabel(source, out, judge="oracle", client=client)
    # the same output as one object judged in this process (worker count does not matter)
    local = tmp_path / "local"
    task = RelabelTask(str(source), str(local), "Box_b_1.0",
                       str(source / "grasps" / "Box_b_1.0.h5"), RelabelSettings.for_judge(
                           "physics"), str(tmp_path / "cache"))
    assert relabel_object(task).ok
    with h5py.File(out / "grasps" / "Box_b_1.0.h5") as f, \
            h5py.File(local / "grasps" / "Box_b_1.0.h5") as g:
        for name in f["grasps/qualities/mujoco"]:
            np.testing.assert_array_equal(f["grasps/qualities/mujoco"][name][()],
                                          g["grasps/qualities/mujoco"][name][()])


def test_out_inside_the_source_is_refused(source):
    with pytest.raises(RelabelRefused, match="outside the source"):
        run_relabel(source, source / "relabelled")
    with pytest.raises(RelabelRefused, match="judge"):
        RelabelSettings.for_judge("flex")


def test_max_grasps_marks_the_rest_not_judged(source, tmp_path):
    task = RelabelTask(str(source), str(tmp_path / "o"), "Box_b_1.0",
                       str(source / "grasps" / "Box_b_1.0.h5"),
                       RelabelSettings.for_judge("physics", max_grasps=1), str(tmp_path / "c"))
    assert relabel_object(task).ok
    with h5py.File(tmp_path / "o" / "grasps" / "Box_b_1.0.h5") as f:
        mj = f["grasps/qualities/mujoco"]
        assert mj["object_in_gripper"][()].tolist() == [1, 0]
        assert mj["reason"][()].tolist() == [0, 5]
        assert np.isnan(mj["object_motion_during_closing_linear"][1])


def test_recorded_settings_are_accepted_again_and_others_refused(tmp_path):
    from acbins.pipeline.relabel import _settings_check

    physics = RelabelSettings.for_judge("physics")
    _settings_check(tmp_path, physics, overwrite=False)
    _settings_check(tmp_path, physics, overwrite=False)  # as recorded (through JSON): accepted
    with pytest.raises(RelabelRefused, match="max_grasps"):
        _settings_check(tmp_path, RelabelSettings.for_judge("physics", 10), overwrite=False)
    _settings_check(tmp_path, RelabelSettings.for_judge("oracle"), overwrite=True)
