"""Tests of acbins.sources.acronym: reading (h5 and old JSON), validation, writing, meshes."""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from acbins.conventions import FINGERTIP_OFFSET
from acbins.errors import SourceError
from acbins.se3 import random_rotations
from acbins.sources.acronym import (
    GraspFile,
    default_root,
    load_mesh,
    read_grasp_file,
    write_grasp_file,
)

MESH_FILE = "meshes/Box/abc123.obj"
NAME = "Box_abc123_0.5.h5"


# --- helpers -----------------------------------------------------------------------------------


def _grasps(rng: np.random.Generator, n: int) -> np.ndarray:
    T = np.zeros((n, 4, 4))
    T[:, :3, :3] = random_rotations(rng, n)
    T[:, :3, 3] = rng.uniform(-0.1, 0.1, (n, 3))
    T[:, 3, 3] = 1.0
    return T


def _source(tmp_path: Path, n: int = 20, seed: int = 0, scale: float = 0.5) -> Path:
    """A source folder with a box mesh (edge 0.1 before scaling) and one grasp file."""
    rng = np.random.default_rng(seed)
    mesh_path = tmp_path / MESH_FILE
    mesh_path.parent.mkdir(parents=True)
    trimesh.creation.box(extents=(0.1, 0.2, 0.3)).export(mesh_path)
    path = tmp_path / "grasps" / NAME
    write_grasp_file(
        path,
        _grasps(rng, n),
        rng.random(n) < 0.5,
        MESH_FILE,
        scale,
        qualities={"object_motion_during_closing_linear": rng.random(n)},
        object_info={"mass": 0.1, "com": np.zeros(3), "density": 150.0, "friction": 1.0},
    )
    return path


def _edit(path: Path, key: str, value=None, delete: bool = False) -> None:
    """Replace (or delete) one dataset of an h5 file in place."""
    with h5py.File(path, "r+") as f:
        del f[key]
        if not delete:
            f[key] = value


def _fails(path: Path, *needles: str, root: Path | None = None) -> SourceError:
    with pytest.raises(SourceError) as info:
        read_grasp_file(path, root=root)
    msg = str(info.value)
    assert str(path) in msg
    for needle in needles:
        assert needle in msg, msg
    return info.value


def _old_json(path: Path, T: np.ndarray, labels, mesh_file: str, scale) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        json.dumps(
            {
                "object": mesh_file,
                "object_scale": scale,
                "transforms": T.tolist(),
                "quality_flex_object_in_gripper": list(labels),
                "quality_number_of_contacts": [2] * len(labels),
            }
        )
    )
    return path


# --- the real sample ---------------------------------------------------------------------------


def test_real_sample_contents(acronym_sample_file):
    gf = read_grasp_file(acronym_sample_file)
    assert gf.path == acronym_sample_file
    assert gf.id == acronym_sample_file.name[: -len(".h5")]
    assert gf.id.endswith("_0.0002682457830986903")
    assert gf.category == "Mug"
    assert gf.mesh_file == "meshes/Mug/10f6e09036350e92b3f21f1137c3c347.obj"
    assert gf.mesh_path == acronym_sample_file.parents[1] / gf.mesh_file
    assert gf.mesh_path.is_absolute() and gf.mesh_path.is_file()
    assert gf.scale == pytest.approx(0.0002682458)
    assert gf.transforms.shape == (2000, 4, 4) and gf.transforms.dtype == np.float64
    assert gf.success.dtype == bool and gf.success.shape == (2000,)
    assert int(gf.success.sum()) == 1290
    assert gf.n_grasps == 2000
    assert gf.gripper["type"] == "panda"
    np.testing.assert_array_equal(gf.gripper["configuration"], [0.04])
    assert set(gf.qualities) == {
        "object_in_gripper",
        *(
            f"object_motion_during_{a}_{b}"
            for a in ("closing", "shaking")
            for b in ("linear", "angular")
        ),
    }
    assert set(gf.object_info) == {"com", "inertia", "mass", "volume", "density", "friction"}
    assert gf.object_info["density"] == 150.0
    assert gf.object_info["inertia"].shape == (3, 3)


def test_real_sample_fingertips_lie_on_the_scaled_mesh(acronym_sample_file):
    gf = read_grasp_file(acronym_sample_file)
    tips = (gf.transforms[gf.success] @ np.array([0.0, 0.0, FINGERTIP_OFFSET, 1.0]))[:, :3]
    mesh = load_mesh(gf)
    _, dist, _ = trimesh.proximity.closest_point(mesh, tips)
    assert np.median(dist) < 0.005
    # the same points miss the mesh as stored (scale not applied): the classic mistake
    raw = trimesh.load(gf.mesh_path, force="mesh")
    _, dist_raw, _ = trimesh.proximity.closest_point(raw, tips)
    assert np.median(dist_raw) > 0.05


def test_real_sample_load_mesh_keeps_the_frame(acronym_sample_file):
    gf = read_grasp_file(acronym_sample_file)
    mesh = load_mesh(acronym_sample_file)  # a path works too
    raw = trimesh.load(gf.mesh_path, force="mesh", process=False)
    assert len(mesh.faces) > 0
    np.testing.assert_allclose(mesh.bounds, raw.bounds * gf.scale, rtol=1e-12, atol=1e-15)


def test_real_sample_rewrite_has_acronyms_layout(acronym_sample_file, tmp_path):
    gf = read_grasp_file(acronym_sample_file)
    out = write_grasp_file(
        tmp_path / acronym_sample_file.name,
        gf.transforms,
        gf.success,
        gf.mesh_file,
        gf.scale,
        qualities=gf.qualities,
        object_info=gf.object_info,
        gripper=gf.gripper,
    )

    def layout(path: Path) -> dict:
        items: dict = {}
        with h5py.File(path, "r") as f:
            assert dict(f.attrs) == {}

            def visit(name, obj):
                if isinstance(obj, h5py.Dataset):
                    items[name] = (
                        obj.dtype.str if obj.dtype.kind != "O" else "O",
                        h5py.check_string_dtype(obj.dtype),
                        obj.shape,
                        obj.chunks,
                        obj.compression,
                        obj.compression_opts,
                        obj[()].tobytes() if obj.dtype.kind != "O" else obj[()],
                        dict(obj.attrs),
                    )
                else:
                    items[name] = ("group", dict(obj.attrs))

            f.visititems(visit)
        return items

    ours, theirs = layout(out), layout(acronym_sample_file)
    assert ours.keys() == theirs.keys()
    for key in theirs:
        assert ours[key] == theirs[key], key
    again = read_grasp_file(out, root=acronym_sample_file.parents[1])
    assert again.mesh_path == gf.mesh_path


# --- round trips -------------------------------------------------------------------------------


def test_write_read_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    T, success = _grasps(rng, 30), rng.random(30) < 0.3
    motion = rng.random(30)
    path = write_grasp_file(
        tmp_path / "grasps" / NAME,
        T,
        success,
        MESH_FILE,
        0.25,
        qualities={"object_motion_during_shaking_angular": motion},
        object_info={"mass": 0.2, "inertia": np.eye(3)},
        gripper={"configuration": np.array([0.03])},
    )
    gf = read_grasp_file(path)
    assert isinstance(gf, GraspFile)
    np.testing.assert_array_equal(gf.transforms, T)
    np.testing.assert_array_equal(gf.success, success)
    np.testing.assert_array_equal(gf.qualities["object_in_gripper"], success.astype(np.int64))
    assert gf.qualities["object_in_gripper"].dtype == np.int64
    np.testing.assert_array_equal(gf.qualities["object_motion_during_shaking_angular"], motion)
    assert gf.scale == 0.25 and gf.mesh_file == MESH_FILE
    assert gf.mesh_path == tmp_path / MESH_FILE
    assert gf.object_info["mass"] == 0.2
    np.testing.assert_array_equal(gf.object_info["inertia"], np.eye(3))
    assert gf.gripper["type"] == "panda"
    np.testing.assert_array_equal(gf.gripper["configuration"], [0.03])
    with h5py.File(path, "r") as f:
        assert f["object/file"][()] == MESH_FILE.encode()
        assert f["gripper/type"][()] == b"panda"
        assert f["object/scale"].dtype == np.float64 and f["object/scale"].shape == ()
        assert f["grasps/transforms"].dtype == np.float64
    assert not list(path.parent.glob(".*"))  # no temporary file left behind


@settings(max_examples=15, deadline=None)
@given(
    n=st.integers(min_value=0, max_value=40),
    seed=st.integers(min_value=0, max_value=2**32 - 1),
    scale=st.floats(min_value=1e-6, max_value=100.0, allow_nan=False),
)
def test_write_read_round_trip_any_size(n, seed, scale):
    rng = np.random.default_rng(seed)
    T, success = _grasps(rng, n), rng.random(n) < 0.5
    with tempfile.TemporaryDirectory() as tmp:
        gf = read_grasp_file(write_grasp_file(Path(tmp) / NAME, T, success, MESH_FILE, scale))
    assert gf.transforms.shape == (n, 4, 4)
    np.testing.assert_array_equal(gf.transforms, T)
    np.testing.assert_array_equal(gf.success, success)
    assert gf.scale == scale


def test_write_is_byte_identical(tmp_path):
    rng = np.random.default_rng(2)
    args = (_grasps(rng, 50), rng.random(50) < 0.5, MESH_FILE, 0.3)
    kwargs = {
        "qualities": {"object_motion_during_closing_angular": rng.random(50)},
        "object_info": {"mass": 0.1, "com": np.ones(3)},
    }
    a = write_grasp_file(tmp_path / "a" / NAME, *args, **kwargs).read_bytes()
    time.sleep(1.05)  # HDF5 timestamps have one-second resolution: make them differ
    b = write_grasp_file(tmp_path / "b" / NAME, *args, **kwargs).read_bytes()
    assert a == b
    c = write_grasp_file(tmp_path / "c" / NAME, *args[:3], 0.31, **kwargs).read_bytes()
    assert c != a


def test_write_has_no_timestamps(tmp_path):
    path = _source(tmp_path)
    with h5py.File(path, "r") as f:
        objs = [f["/"]]
        f.visititems(lambda _, obj: objs.append(obj))
        assert len(objs) > 10
        assert [o.name for o in objs if o.id.get_create_plist().get_obj_track_times()] == []
        assert [o.name for o in objs if h5py.h5o.get_info(o.id).mtime != 0] == []


def test_write_rejects_what_read_would_reject(tmp_path):
    rng = np.random.default_rng(3)
    T = _grasps(rng, 4)
    out = tmp_path / NAME
    bent = T.copy()
    bent[2, :3, :3] *= 1.1
    with pytest.raises(ValueError, match="not rigid"):
        write_grasp_file(out, bent, np.ones(4, bool), MESH_FILE, 1.0)
    with pytest.raises(ValueError, match=r"expected \(4,\)"):
        write_grasp_file(out, T, np.ones(3, bool), MESH_FILE, 1.0)
    with pytest.raises(ValueError, match="scale"):
        write_grasp_file(out, T, np.ones(4, bool), MESH_FILE, 0.0)
    with pytest.raises(ValueError, match="mesh_file"):
        write_grasp_file(out, T, np.ones(4, bool), "", 1.0)
    with pytest.raises(ValueError, match="disagrees"):
        write_grasp_file(
            out, T, np.ones(4, bool), MESH_FILE, 1.0, qualities={"object_in_gripper": np.zeros(4)}
        )
    assert not out.exists()


def test_read_old_json_format(tmp_path):
    rng = np.random.default_rng(4)
    T = _grasps(rng, 12)
    labels = [1, 0] * 6
    path = _old_json(tmp_path / "grasps" / "Box_abc123_0.5.json", T, labels, MESH_FILE, 0.5)
    mesh_path = tmp_path / MESH_FILE
    mesh_path.parent.mkdir(parents=True)
    trimesh.creation.box(extents=(0.1, 0.2, 0.3)).export(mesh_path)
    gf = read_grasp_file(path)
    assert gf.id == "Box_abc123_0.5" and gf.category == "Box"
    np.testing.assert_allclose(gf.transforms, T, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(gf.success, np.array(labels) == 1)
    assert gf.scale == 0.5 and gf.mesh_path == mesh_path
    assert set(gf.qualities) == {"object_in_gripper"}
    np.testing.assert_allclose(load_mesh(gf).extents, [0.05, 0.1, 0.15])


def test_root_rule(tmp_path):
    inside = _source(tmp_path / "src")
    assert default_root(inside) == tmp_path / "src"
    assert read_grasp_file(inside).mesh_path == tmp_path / "src" / MESH_FILE
    loose = tmp_path / "loose" / NAME
    loose.parent.mkdir()
    loose.write_bytes(inside.read_bytes())
    assert default_root(loose) == tmp_path / "loose"
    assert read_grasp_file(loose).mesh_path == tmp_path / "loose" / MESH_FILE
    assert read_grasp_file(loose, root=tmp_path / "src").mesh_path == inside.parents[1] / MESH_FILE


def test_load_mesh_applies_scale_and_does_not_recentre(tmp_path):
    path = _source(tmp_path, scale=0.5)
    mesh_path = tmp_path / MESH_FILE
    off_centre = trimesh.creation.box(extents=(0.1, 0.2, 0.3))
    off_centre.apply_translation([1.0, 2.0, 3.0])
    # a scene of two geometries is concatenated into one mesh
    scene = trimesh.Scene([off_centre, trimesh.creation.box(extents=(0.1, 0.1, 0.1))])
    scene.export(mesh_path)
    mesh = load_mesh(read_grasp_file(path))
    assert isinstance(mesh, trimesh.Trimesh)
    assert len(mesh.faces) == 24
    np.testing.assert_allclose(mesh.bounds, [[-0.025, -0.025, -0.025], [0.525, 1.05, 1.575]])


# --- bad inputs --------------------------------------------------------------------------------


def test_missing_file(tmp_path):
    _fails(tmp_path / NAME, "does not exist")


def test_truncated_file(tmp_path):
    path = _source(tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    _fails(path, "truncated")


def test_corrupt_data_chunk_is_wrapped(tmp_path):
    path = _source(tmp_path)
    with h5py.File(path, "r") as f:
        info = f["grasps/transforms"].id.get_chunk_info(0)
    data = bytearray(path.read_bytes())
    data[info.byte_offset : info.byte_offset + info.size] = b"\xff" * info.size
    path.write_bytes(bytes(data))
    _fails(path, "cannot read grasp file")


def test_not_hdf5(tmp_path):
    path = tmp_path / "grasps" / NAME
    path.parent.mkdir()
    path.write_text("this is not HDF5\n")
    _fails(path, "not an HDF5 file")


def test_empty_h5(tmp_path):
    path = tmp_path / NAME
    path.write_bytes(b"")
    _fails(path, "HDF5")


def test_not_json(tmp_path):
    path = tmp_path / "Box_abc_1.0.json"
    path.write_bytes(b"\x89HDF\r\n\x1a\n\x00\xff garbage")
    _fails(path, "not a JSON file")


def test_json_not_an_object(tmp_path):
    path = tmp_path / "Box_abc_1.0.json"
    path.write_text("[1, 2, 3]")
    _fails(path, "expected an object")


def test_unsupported_suffix(tmp_path):
    path = tmp_path / "Box_abc_1.0.txt"
    path.write_text("x")
    _fails(path, "unsupported grasp file suffix", ".txt")


@pytest.mark.parametrize(
    "key",
    ["grasps/transforms", "grasps/qualities/flex/object_in_gripper", "object/file", "object/scale"],
)
def test_missing_h5_key(tmp_path, key):
    path = _source(tmp_path)
    _edit(path, key, delete=True)
    _fails(path, "missing key", key)


def test_missing_h5_group(tmp_path):
    path = _source(tmp_path)
    _edit(path, "grasps/qualities", delete=True)
    _fails(path, "missing key", "grasps/qualities/flex/object_in_gripper")


@pytest.mark.parametrize(
    "key", ["object", "object_scale", "transforms", "quality_flex_object_in_gripper"]
)
def test_missing_json_key(tmp_path, key):
    path = _old_json(
        tmp_path / "B_a_1.json", _grasps(np.random.default_rng(0), 3), [1, 0, 1], MESH_FILE, 1.0
    )
    data = json.loads(path.read_text())
    del data[key]
    path.write_text(json.dumps(data))
    _fails(path, "missing key", f"'{key}'")


def test_key_that_is_a_group(tmp_path):
    path = _source(tmp_path)
    with h5py.File(path, "r+") as f:
        del f["object/file"]
        f.create_group("object/file")
    _fails(path, "'object/file' is a group")


@pytest.mark.parametrize("shape", [(20, 3, 4), (20, 16), (4, 4)])
def test_transforms_wrong_shape(tmp_path, shape):
    path = _source(tmp_path)
    _edit(path, "grasps/transforms", np.zeros(shape))
    _fails(path, "grasps/transforms", f"shape {shape}", "(G, 4, 4)")


def test_transforms_not_numbers(tmp_path):
    path = _source(tmp_path)
    _edit(path, "grasps/transforms", np.array(["a", "b"], dtype=h5py.string_dtype()))
    _fails(path, "grasps/transforms", "dtype")


def test_json_transforms_ragged(tmp_path):
    path = tmp_path / "B_a_1.json"
    path.write_text(
        json.dumps(
            {
                "object": MESH_FILE,
                "object_scale": 1.0,
                "transforms": [[1, 2], [3]],
                "quality_flex_object_in_gripper": [1],
            }
        )
    )
    _fails(path, "'transforms' is not a numeric array")


def test_transforms_not_finite(tmp_path):
    path = _source(tmp_path)
    with h5py.File(path, "r") as f:
        T = f["grasps/transforms"][()]
    T[3, 0, 3] = np.nan
    T[9, 1, 1] = np.inf
    _edit(path, "grasps/transforms", T)
    _fails(path, "2 of 20 transforms are not finite", "first at index 3")


def test_transforms_not_rigid(tmp_path):
    path = _source(tmp_path)
    with h5py.File(path, "r") as f:
        T = f["grasps/transforms"][()]
    T[5, :3, :3] *= 1.01  # scaled
    T[7, :3, 0] *= -1  # a reflection: det -1
    T[11, 3, :3] = [0.0, 0.1, 0.0]  # not a rigid bottom row
    _edit(path, "grasps/transforms", T)
    _fails(path, "3 of 20 transforms are not rigid", "first at index 5")


def test_json_transforms_not_rigid(tmp_path):
    T = _grasps(np.random.default_rng(5), 4)
    T[2, :3, :3] *= 2.0
    path = _old_json(tmp_path / "B_a_1.json", T, [1, 1, 0, 0], MESH_FILE, 1.0)
    _fails(path, "'transforms'", "1 of 4 transforms are not rigid", "first at index 2")


@pytest.mark.parametrize("n", [19, 21])
def test_labels_wrong_length(tmp_path, n):
    path = _source(tmp_path)
    _edit(path, "grasps/qualities/flex/object_in_gripper", np.ones(n, np.int64))
    _fails(path, "object_in_gripper", f"shape ({n},)", "expected (20,)")


def test_other_quality_wrong_length(tmp_path):
    path = _source(tmp_path)
    key = "grasps/qualities/flex/object_motion_during_closing_linear"
    _edit(path, key, np.ones(3))
    _fails(path, key, "shape (3,)", "expected (20, ...)")


def test_json_labels_wrong_length(tmp_path):
    path = _old_json(
        tmp_path / "B_a_1.json", _grasps(np.random.default_rng(0), 3), [1, 0], MESH_FILE, 1.0
    )
    _fails(path, "quality_flex_object_in_gripper", "expected (3,)")


def test_labels_not_binary(tmp_path):
    path = _source(tmp_path)
    labels = np.zeros(20, np.int64)
    labels[4] = 2
    _edit(path, "grasps/qualities/flex/object_in_gripper", labels)
    _fails(path, "object_in_gripper", "must be 0 or 1", "first at index 4")


@pytest.mark.parametrize("scale", [0.0, -0.5, np.nan, np.inf])
def test_bad_scale(tmp_path, scale):
    path = _source(tmp_path)
    _edit(path, "object/scale", np.float64(scale))
    _fails(path, "object/scale", "finite number > 0")


def test_scale_not_a_number(tmp_path):
    path = _source(tmp_path)
    _edit(path, "object/scale", np.array([1.0, 2.0]))
    _fails(path, "object/scale", "must be one number")


def test_json_bad_scale(tmp_path):
    path = _old_json(
        tmp_path / "B_a_1.json", _grasps(np.random.default_rng(0), 2), [1, 0], MESH_FILE, -1.0
    )
    _fails(path, "object_scale", "finite number > 0")


def test_empty_mesh_file_name(tmp_path):
    path = _source(tmp_path)
    _edit(path, "object/file", "")
    _fails(path, "object/file", "empty")


# --- bad meshes (checked by load_mesh) ---------------------------------------------------------


def _mesh_fails(grasp_path: Path, *needles: str) -> None:
    gf = read_grasp_file(grasp_path)
    with pytest.raises(SourceError) as info:
        load_mesh(gf)
    msg = str(info.value)
    assert info.value.path == str(gf.mesh_path)
    assert str(gf.mesh_path) in msg and str(grasp_path) in msg
    for needle in needles:
        assert needle in msg, msg


def test_mesh_missing(tmp_path):
    path = _source(tmp_path)
    (tmp_path / MESH_FILE).unlink()
    _mesh_fails(path, "does not exist")


def test_mesh_is_a_folder(tmp_path):
    path = _source(tmp_path)
    (tmp_path / MESH_FILE).unlink()
    (tmp_path / MESH_FILE).mkdir()
    _mesh_fails(path, "not a file")


@pytest.mark.parametrize(
    ("suffix", "data", "why"),
    [
        # not UTF-8 and no vertex lines: read as Latin-1, it holds no faces
        (
            ".obj",
            bytes(np.random.default_rng(0).integers(128, 256, 300, dtype=np.uint8)),
            "no faces",
        ),
        (".ply", b"\x00\x01 not a ply file at all", "unreadable mesh"),
        (".stl", b"just some words in a file\n", "no faces"),
    ],
)
def test_mesh_unreadable(tmp_path, suffix, data, why):
    rng = np.random.default_rng(0)
    mesh_file = f"meshes/Box/abc123{suffix}"
    path = write_grasp_file(
        tmp_path / "grasps" / NAME, _grasps(rng, 3), np.ones(3, bool), mesh_file, 1.0
    )
    (tmp_path / mesh_file).parent.mkdir(parents=True)
    (tmp_path / mesh_file).write_bytes(data)
    _mesh_fails(path, why)


@pytest.mark.parametrize(
    "text",
    ["", "hello world\nthis is not a mesh\n", "v 0 0 0\nv 1 0 0\nv 0 1 0\n"],
    ids=["empty", "prose", "points-only"],
)
def test_mesh_without_faces(tmp_path, text):
    path = _source(tmp_path)
    (tmp_path / MESH_FILE).write_text(text)
    _mesh_fails(path, "no faces")


def test_obj_that_is_not_utf8_still_loads(tmp_path):
    path = _source(tmp_path, scale=2.0)
    mesh_path = tmp_path / MESH_FILE
    text = "# made by Ren\u00e9's exporter\n" + mesh_path.read_text()
    mesh_path.write_bytes(text.encode("latin-1"))
    with pytest.raises(UnicodeDecodeError):
        mesh_path.read_bytes().decode("utf-8")
    mesh = load_mesh(read_grasp_file(path))
    np.testing.assert_allclose(mesh.extents, [0.2, 0.4, 0.6])
