"""`acbins check-labels`: the oracle against a folder's own labels, failures recorded."""

from __future__ import annotations

import json

import numpy as np
import trimesh
from typer.testing import CliRunner

from acbins.cli.app import app
from acbins.grasps.check import check_source
from acbins.sources.acronym import write_grasp_file

runner = CliRunner()


def _folder(tmp_path, n_bad_mesh=0):
    """One box object with two hand-made grasps (one across the thin side, one in empty space)
    labelled (True, False), plus objects whose mesh is missing."""
    root = tmp_path / "src"
    (root / "meshes" / "Box").mkdir(parents=True)
    trimesh.creation.box((0.04, 0.2, 0.2)).export(root / "meshes" / "Box" / "b.obj")
    good = np.eye(4)
    good[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # approach along -y, closing along x
    good[:3, 3] = [0, 0.1 + 0.1034 - 0.01, 0]  # fingertips 1 cm into the box's top edge
    miss = np.eye(4)
    miss[:3, 3] = [1.0, 1.0, 1.0]
    write_grasp_file(root / "grasps" / "Box_b_1.0.h5", np.stack([good, miss]),
                     np.array([True, False]), "meshes/Box/b.obj", 1.0)
    for i in range(n_bad_mesh):
        write_grasp_file(root / "grasps" / f"Gone_{i}_1.0.h5", np.stack([good]),
                         np.array([True]), f"meshes/Gone/{i}.obj", 1.0)
    return root


def test_agreement_on_hand_made_labels(tmp_path):
    report = check_source(_folder(tmp_path))
    c = report.agreement.per_object["Box_b_1.0"]
    assert (c.tp, c.fp, c.fn, c.tn) == (1, 0, 0, 1)
    assert report.failures == {}


def test_a_missing_mesh_is_a_failure_and_the_others_go_on(tmp_path):
    root = _folder(tmp_path, n_bad_mesh=1)
    result = runner.invoke(app, ["check-labels", str(root), "--json"])
    assert result.exit_code == 1
    report = json.loads(result.stdout)
    assert report["overall"]["tp"] == 1 and report["overall"]["tn"] == 1
    assert "Gone_0_1.0" in report["failures"]
    assert "Gone/0.obj" in report["failures"]["Gone_0_1.0"]


def test_real_sample_agreement_is_above_chance(acronym_sample):
    result = runner.invoke(app, ["check-labels", str(acronym_sample), "--json"])
    assert result.exit_code == 0, result.output
    overall = json.loads(result.stdout)["overall"]
    assert overall["tp"] + overall["fn"] == 1290
    # above always answering "success" (1290 / 2000): the oracle carries information
    assert overall["accuracy"] > 1290 / 2000


def test_several_folders_are_checked_together(tmp_path):
    a = _folder(tmp_path / "a")
    b = tmp_path / "b" / "src"
    (b / "meshes" / "Box").mkdir(parents=True)
    trimesh.creation.box((0.04, 0.2, 0.2)).export(b / "meshes" / "Box" / "c.obj")
    miss = np.eye(4)
    miss[:3, 3] = [1.0, 1.0, 1.0]
    write_grasp_file(b / "grasps" / "Box_c_1.0.h5", np.stack([miss]), np.array([True]),
                     "meshes/Box/c.obj", 1.0)
    result = runner.invoke(app, ["check-labels", str(a), str(b), "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert set(report["per_object"]) == {"Box_b_1.0", "Box_c_1.0"}
    assert report["per_object"]["Box_c_1.0"]["fn"] == 1  # a miss labelled a success
    o = report["overall"]
    assert (o["tp"], o["fp"], o["fn"], o["tn"]) == (1, 0, 1, 1)
