"""`acbins synth --judge physics`: built-in or user objects labelled by the shake test."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from acbins.sources.acronym import read_grasp_file
from acbins.sources.folder import list_grasp_files
from acbins.synth.build import synth_folder


def test_synth_with_the_physics_judge(tmp_path, monkeypatch):
    monkeypatch.setenv("ACBINS_CACHE", str(tmp_path / "cache"))
    meshes = tmp_path / "meshes_in"
    meshes.mkdir()
    trimesh.creation.box((0.03, 0.05, 0.04)).export(meshes / "box.obj")
    report = synth_folder(tmp_path / "out", meshes=meshes, grasps=24, judge="physics")
    assert not report.failures
    (path,) = list_grasp_files(tmp_path / "out")
    src = read_grasp_file(path)
    assert src.n_grasps == 24
    # a 3 x 5 x 4 cm box fits the hand everywhere: most collision-free candidates hold
    assert 0 < src.success.mean() <= 1
    from acbins.sim import judge_grasps
    from acbins.sources.acronym import load_mesh

    again = judge_grasps(load_mesh(src), src.transforms, object_info=src.object_info)
    np.testing.assert_array_equal(again.success, src.success)  # the file holds its labels


def test_synth_refuses_an_unknown_judge(tmp_path):
    with pytest.raises(ValueError, match="judge"):
        synth_folder(tmp_path / "out", objects=1, judge="flex")
