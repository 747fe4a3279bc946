"""`acbins validate`: a good store passes; every injected defect is named."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import zarr
from store_factory import make_store
from typer.testing import CliRunner
from zarr.storage import LocalStore

import acbins.store as S
from acbins import se3
from acbins.bins import BinSpec
from acbins.cli.app import app
from acbins.store.check_labels import label_mismatches
from acbins.store.validate import Defect, check_schemas, format_report, validate

SCHEMAS = Path(__file__).resolve().parents[1] / "schemas"


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    """Objects 0 and 2 done and labelled (y8p4, y4p2), 1 failed, 3 pending."""
    p = tmp_path_factory.mktemp("pristine") / "s.zarr"
    return make_store(p, n_objects=4, failed=(1,), pending=(3,), specs=("y8p4", "y4p2"))


@pytest.fixture
def fs(pristine, tmp_path):
    p = tmp_path / "s.zarr"
    shutil.copytree(pristine.path, p)
    return dataclasses.replace(pristine, path=p)


def arr(path: Path, name: str) -> zarr.Array:
    return zarr.open_array(LocalStore(path), path=name, mode="r+")


def edit_json(file: Path, change) -> None:
    doc = json.loads(file.read_text())
    change(doc)
    file.write_text(json.dumps(doc))


def report(path: Path, **kw) -> str:
    return format_report(validate(path, **kw))


def test_the_factory_store_is_valid(fs):
    assert validate(fs.path, sample=None) == []
    args = ["validate", str(fs.path), "--all-views", "--schemas", str(SCHEMAS)]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0 and "valid" in r.output


def test_views_without_points_are_not_missing_data(tmp_path):
    fs = make_store(tmp_path / "e.zarr", empty_views={0: {0, 1, 2, 3}})
    # zarr wrote no points or n_points shard for object 0: all fill value, and legitimately so
    assert not (fs.path / "views/points/c/0").exists()
    assert not (fs.path / "views/n_points/c/0").exists()
    assert validate(fs.path, sample=None) == []


def test_format_1_0_store_without_source_index(tmp_path):
    fs = make_store(tmp_path / "old.zarr", source_index=False)
    assert validate(fs.path) == []  # written without source_index: the fill, -1, is legit
    shutil.rmtree(fs.path / "grasps/source_index")
    assert "grasps/source_index: array is missing" in report(fs.path)
    edit_json(fs.path / "zarr.json", lambda d: d["attributes"].update(format_version="1.0.0"))
    assert validate(fs.path) == []  # 1.0 had no such array


def test_not_a_semantic_format_version(fs):
    edit_json(fs.path / "zarr.json", lambda d: d["attributes"].update(format_version="1.0"))
    (d,) = validate(fs.path)
    assert d.where == "root" and "not a semantic version: '1.0'" in d.what


def test_newer_major_version_is_refused(fs):
    edit_json(fs.path / "zarr.json", lambda d: d["attributes"].update(format_version="2.0.0"))
    with pytest.raises(S.StoreVersionError, match="newer than this acbins reads"):
        validate(fs.path)
    r = CliRunner().invoke(app, ["validate", str(fs.path)])
    assert r.exit_code == 2 and "refused" in r.output and "upgrade acbins" in r.output


def test_not_a_store(tmp_path):
    (d,) = validate(tmp_path)
    assert "no zarr store here" in str(d)
    r = CliRunner().invoke(app, ["validate", str(tmp_path)])
    assert r.exit_code == 1 and "no zarr store here" in r.output


def test_changed_conventions_and_intrinsics(fs):
    def change(doc):
        doc["attributes"]["conventions"]["yaw_convention"] = "atan2_plus_pi"
        doc["attributes"]["conventions"].pop("fingertip_offset_m")
        doc["attributes"]["intrinsics"]["fx"] = 500.0

    edit_json(fs.path / "zarr.json", change)
    text = report(fs.path)
    assert "root conventions: 'yaw_convention' is 'atan2_plus_pi', this code uses" in text
    assert "root conventions: 'fingertip_offset_m' is missing" in text
    assert "root intrinsics: fx is 500.0" in text


def test_wrong_shape_dtype_and_fill(fs):
    edit_json(fs.path / "views/n_points/zarr.json", lambda d: d.update(shape=[17]))
    g = zarr.open_group(LocalStore(fs.path), mode="r+")
    g.create_array(
        "grasps/success",
        shape=(4, 20),
        dtype="u1",
        chunks=(1, 20),
        shards=(1, 20),
        fill_value=0,
        dimension_names=("object", "grasp"),
        overwrite=True,
    )
    edit_json(fs.path / "labels/y4p2/zarr.json", lambda d: d.update(fill_value=0))
    text = report(fs.path)
    assert "views/n_points: shape is (17,), expected (16,)" in text
    assert "grasps/success: dtype is uint8, expected bool" in text
    assert "labels/y4p2: fill value is 0, expected 255" in text
    assert "per-object data not checked" in text


def test_wrong_shards(fs):
    g = zarr.open_group(LocalStore(fs.path), mode="r+")
    g.create_array(
        "views/camera_pose",
        shape=(16, 4, 4),
        dtype="f4",
        chunks=(8, 4, 4),
        fill_value=0.0,
        dimension_names=("object_view", "row", "col"),
        overwrite=True,
    )
    assert "views/camera_pose: shards are None, expected (4, 4, 4)" in report(fs.path)


def test_nan_in_a_done_object(fs):
    arr(fs.path, "views/points")[2 * 4 + 1, 5, 0] = np.nan
    arr(fs.path, "grasps/pose")[0, 3, 0, 0] = np.inf
    ds = validate(fs.path)
    text = format_report(ds)
    oid2, oid0 = fs.objects[2].id, fs.objects[0].id
    assert f"views/points, object 2 ({oid2}): holds NaN or inf (1 of 768)" in text
    assert f"grasps/pose, object 0 ({oid0}): holds NaN or inf (1 of 320)" in text
    assert any(d.index == 2 and "sha256" in d.what for d in ds)  # the hash sees it too


def test_nan_outside_done_objects_is_fine(fs):
    arr(fs.path, "views/points")[3 * 4, 0, 0] = np.nan  # object 3 is pending
    assert validate(fs.path) == []


def test_grasps_inconsistent_with_pose_and_camera(fs):
    g = arr(fs.path, "views/grasps")
    row = g[1]
    row[3, 0] += 0.01  # 1 cm off in object 0, view 1
    g[1] = row
    cam = arr(fs.path, "views/camera_pose")
    c = cam[2 * 4 + 2].astype(np.float64)
    c[:3, :3] = se3.rotation_about(np.array([0.0, 0.0, 1.0]), 0.3) @ c[:3, :3]  # still rigid
    cam[2 * 4 + 2] = c
    text = report(fs.path, sample=None)
    assert f"views/grasps, object 0 ({fs.objects[0].id}): inconsistent" in text
    assert "1 of 80 sampled grasps" in text
    assert f"views/grasps, object 2 ({fs.objects[2].id}): inconsistent" in text
    assert "20 of 80 sampled grasps" in text
    assert "not rigid" not in text


def test_sample_limits_the_views_checked(fs):
    g = arr(fs.path, "views/grasps")
    row = g[1]
    row[:, 0] += 0.05
    g[1] = row
    hits = ["inconsistent" in report(fs.path, sample=1, seed=s) for s in range(12)]
    assert any(hits) and not all(hits)  # view 1 of 4 is drawn only some of the time


def test_non_rigid_poses_bad_quaternions_points_behind(fs):
    cam = arr(fs.path, "views/camera_pose")
    c = cam[0]
    c[:3, :3] *= 1.1
    cam[0] = c
    g = arr(fs.path, "views/grasps")
    row = g[4 * 2]
    row[0, 3:] = -row[0, 3:]  # same rotation, but w < 0
    row[1, 3:] *= 2.0  # not unit
    g[4 * 2] = row
    p = arr(fs.path, "views/points")
    v = p[2]
    v[0, 2] = -0.1
    v[60, 2] = -0.1  # past n_points = 50 of view 2: padding, not judged
    p[2] = v
    text = report(fs.path, sample=None)
    assert "views/camera_pose, object 0" in text and "not rigid transforms (1 of 4)" in text
    assert "quaternions with w < 0 (convention: w >= 0) (1 of 80)" in text
    assert "quaternions not of unit length (1 of 80)" in text
    assert "valid points at or behind the camera (z <= 0) (1 of 171)" in text


def test_labels_inconsistent_unwritten_and_out_of_range(fs):
    lab = arr(fs.path, "labels/y8p4")
    block = lab[0:4]
    block[0, 0, 1] = (block[0, 0, 1] + 4) % 8  # another valid bin
    block[1, 1] = 255  # unwritten
    block[2, 2, 0] = 6  # c_pitch >= 4
    lab[0:4] = block
    text = report(fs.path)
    where = f"labels/y8p4, object 0 ({fs.objects[0].id})"
    assert f"{where}: labels differ from the bins of views/grasps (1 of 80)" in text
    assert f"{where}: unwritten labels (fill value 255) (1 of 80)" in text
    assert f"{where}: labels out of range (c_pitch < 4, c_yaw < 8) (1 of 80)" in text
    assert f"{where}: differ from what the labeller recorded (sha256)" in text
    assert "labels/y4p2" not in text


def test_label_mismatch_tolerates_only_edges():
    spec = BinSpec(8, 4)
    # approach exactly on the yaw edge 45 deg (pitch 90 deg) and one well inside a bin
    R_edge = se3.rotation_about(np.array([0.0, 0.0, 1.0]), np.pi / 4) @ se3.rotation_about(
        np.array([0.0, 1.0, 0.0]), np.pi / 2
    )
    T = np.eye(4)[None].repeat(2, 0)
    T[0, :3, :3] = R_edge
    T[1, :3, :3] = se3.rotation_about(np.array([1.0, 1.0, 0.3]), 1.0)
    g7 = se3.pose_to_7(T)
    lab = spec.label_poses(T)
    assert not label_mismatches(lab, g7, spec).any()
    other = lab.copy()
    other[:, 1] = (other[:, 1] + 7) % 8  # one yaw bin down: across the edge for grasp 0
    assert label_mismatches(other, g7, spec).tolist() == [False, True]


def test_done_object_with_missing_shard(fs):
    (fs.path / "views/grasps/c/2/0/0").unlink()
    (fs.path / "labels/y4p2/c/0/0/0").unlink()
    text = report(fs.path)
    assert f"views/grasps, object 2 ({fs.objects[2].id}): done, but its shard is missing" in text
    assert f"labels/y4p2, object 0 ({fs.objects[0].id}): labels done, but their shard" in text


def test_n_points_shard_missing_while_points_exist(fs):
    (fs.path / "views/n_points/c/0").unlink()
    text = report(fs.path)
    assert "views/n_points, object 0" in text and "shard is missing but views/points" in text


def test_records(fs):
    S.write_failure(fs.path, 0, "render", "stale")  # object 0 is also done
    edit_json(fs.path / "done/000002/zarr.json", lambda d: d["attributes"].update(id="other"))
    S.write_labels(fs.path, BinSpec(8, 4), 3, np.zeros((4, 20, 2), np.uint8))  # 3 is pending
    (fs.path / "done/000007").mkdir()
    (fs.path / "done/000007/zarr.json").write_text("{}")
    text = report(fs.path)
    assert "failures: objects both done and failed: 0" in text
    assert "done/000002: record of object 2 says id 'other'" in text
    # object 2's done-record no longer counts, so its labels are orphans too
    assert "labels/y8p4: labels done for objects whose data are not done: 2, 3" in text
    assert "done/000007: record for object 7, but the store has 4" in text


def test_unreadable_record(fs):
    (fs.path / "done/000000/zarr.json").write_text("{not json")
    assert "done/000000: record of object 0 is unreadable or invalid" in report(fs.path)


def test_label_spec_attributes(fs):
    def change(doc):
        doc["attributes"]["yaw_convention"] = "atan2_plus_pi"

    edit_json(fs.path / "labels/y4p2/zarr.json", change)
    assert "labels/y4p2: yaw_convention is 'atan2_plus_pi'" in report(fs.path)


def test_success_flipped_after_write_is_seen_by_the_hash(fs):
    s = arr(fs.path, "grasps/success")
    s[0, 0] = not s[0, 0]
    (d,) = validate(fs.path)
    assert d.index == 0 and d.where.startswith("data, object 0") and "sha256" in d.what


def test_only_chosen_objects(fs):
    arr(fs.path, "views/points")[0, 0, 0] = np.nan
    assert validate(fs.path, objects=[2]) == []
    assert validate(fs.path, objects=[0])


def test_schemas_drift(tmp_path):
    d = tmp_path / "schemas"
    shutil.copytree(SCHEMAS, d)
    assert check_schemas(d) == []
    f = d / "store-1.json"
    f.write_text(f.read_text().replace('"counts"', '"count"', 1))
    (d / "done-record-1.json").unlink()
    (d / "old-1.json").write_text("{}")
    text = format_report(check_schemas(d))
    assert "store-1.json: drifted from the code's models" in text
    assert "done-record-1.json: missing" in text
    assert "old-1.json: not generated by the code's models" in text
    assert check_schemas(SCHEMAS) == [], "the repository's schemas/ drifted from the models"


def test_cli_names_every_defect(fs, tmp_path):
    arr(fs.path, "views/points")[0, 0, 0] = np.nan
    (fs.path / "views/grasps/c/2/0/0").unlink()
    bad = tmp_path / "schemas"
    bad.mkdir()
    r = CliRunner().invoke(app, ["validate", str(fs.path), "--schemas", str(bad)])
    assert r.exit_code == 1
    ds = validate(fs.path) + check_schemas(bad)
    assert f"{len(ds)} defects" in r.output
    for d in ds:
        assert str(d) in r.output
    assert isinstance(ds[0], Defect)


def test_negative_source_index(fs):
    arr(fs.path, "grasps/source_index")[2, 0] = -5
    text = report(fs.path)
    assert f"grasps/source_index, object 2 ({fs.objects[2].id}): negative" in text


def test_a_valid_store_still_says_what_it_lacks(tmp_path):
    from acbins.cli.app import app

    incomplete = make_store(tmp_path / "i.zarr", n_objects=4, failed=(1,), pending=(3,), specs=())
    r = CliRunner().invoke(app, ["validate", str(incomplete.path)])
    assert r.exit_code == 0, r.output
    out = " ".join(r.output.split())
    assert "valid" in out and "1 object failed" in out and "--status failed" in out
    assert "1 object not rendered yet" in out and "no labels yet (acbins label" in out
    r = CliRunner().invoke(app, ["validate", str(make_store(tmp_path / "c.zarr").path)])
    assert r.exit_code == 0 and "note:" not in r.output
