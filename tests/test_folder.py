"""Tests of acbins.sources.folder: listing an Acronym-style folder, object ids, hashing."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acbins.errors import SourceError
from acbins.sources.folder import list_grasp_files, object_id, sha256_file

STEM = "Mug_10f6e09036350e92b3f21f1137c3c347_0.0002682457830986903"


def _touch(path: Path, data: bytes = b"x") -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


def test_object_id_keeps_the_scale_dots():
    assert object_id(f"/a/grasps/{STEM}.h5") == STEM
    assert object_id(Path(f"{STEM}.json")) == STEM
    assert object_id(f"{STEM}.hdf5") == STEM


def test_object_id_without_a_grasp_suffix_is_the_whole_name():
    # Path.stem would cut the scale at its last dot; object_id must not.
    assert object_id(STEM) == STEM
    assert Path(STEM).stem != STEM


@settings(max_examples=50, deadline=None)
@given(
    category=st.from_regex(r"[A-Za-z]{1,12}", fullmatch=True),
    digest=st.from_regex(r"[0-9a-f]{32}", fullmatch=True),
    scale=st.floats(min_value=1e-6, max_value=10.0, allow_nan=False),
    suffix=st.sampled_from([".h5", ".json", ".hdf5"]),
)
def test_object_id_round_trips_any_acronym_name(category, digest, scale, suffix):
    stem = f"{category}_{digest}_{scale!r}"
    assert object_id(Path("grasps") / f"{stem}{suffix}") == stem


def test_list_grasp_files_sorted_by_name_with_json(tmp_path):
    grasps = tmp_path / "grasps"
    for name in ["b_2_1.0.h5", "a_1_0.5.json", "C_3_2.0.h5", "a_0_0.1.h5"]:
        _touch(grasps / name)
    files = list_grasp_files(tmp_path)
    assert [p.name for p in files] == sorted(p.name for p in files)
    assert {p.name for p in files} == {"b_2_1.0.h5", "a_1_0.5.json", "C_3_2.0.h5", "a_0_0.1.h5"}
    assert all(p.parent == grasps for p in files)


def test_list_grasp_files_skips_hidden_and_other_suffixes_but_lists_folders(tmp_path):
    grasps = tmp_path / "grasps"
    _touch(grasps / "Mug_a_1.0.h5")
    _touch(grasps / "._Mug_a_1.0.h5")  # macOS sidecar
    _touch(grasps / ".Mug_b_1.0.h5.123.tmp")  # an unfinished write
    _touch(grasps / "notes.txt")
    (grasps / "sub.h5").mkdir()  # listed: the plan records it as a failed object (issue 16)
    assert [p.name for p in list_grasp_files(tmp_path)] == ["Mug_a_1.0.h5", "sub.h5"]


def test_list_grasp_files_missing_root(tmp_path):
    root = tmp_path / "nowhere"
    with pytest.raises(SourceError, match="does not exist") as info:
        list_grasp_files(root)
    assert str(root) in str(info.value)


def test_list_grasp_files_root_is_a_file(tmp_path):
    root = _touch(tmp_path / "file")
    with pytest.raises(SourceError, match="not a folder") as info:
        list_grasp_files(root)
    assert str(root) in str(info.value)


def test_list_grasp_files_without_grasps_folder(tmp_path):
    (tmp_path / "meshes").mkdir()
    with pytest.raises(SourceError, match="grasps/") as info:
        list_grasp_files(tmp_path)
    assert str(tmp_path / "grasps") in str(info.value)


def test_list_grasp_files_empty_grasps_folder(tmp_path):
    _touch(tmp_path / "grasps" / "readme.md")
    with pytest.raises(SourceError, match="no grasp files") as info:
        list_grasp_files(tmp_path)
    assert str(tmp_path / "grasps") in str(info.value)


def test_list_grasp_files_duplicate_ids(tmp_path):
    _touch(tmp_path / "grasps" / "Mug_a_1.0.h5")
    _touch(tmp_path / "grasps" / "Mug_a_1.0.json")
    with pytest.raises(SourceError, match=re.escape("Mug_a_1.0")):
        list_grasp_files(tmp_path)


def test_list_grasp_files_real_sample(acronym_sample):
    files = list_grasp_files(acronym_sample)
    assert [object_id(p) for p in files] == [STEM]


def test_sha256_file_matches_hashlib_for_any_chunk_size(tmp_path):
    data = bytes(range(256)) * 41 + b"tail"
    path = _touch(tmp_path / "m.obj", data)
    want = hashlib.sha256(data).hexdigest()
    assert sha256_file(path) == want
    assert sha256_file(path, chunk_size=7) == want
    assert sha256_file(_touch(tmp_path / "e", b"")) == hashlib.sha256(b"").hexdigest()


def test_sha256_file_missing(tmp_path):
    path = tmp_path / "missing.obj"
    with pytest.raises(SourceError) as info:
        sha256_file(path)
    assert str(path) in str(info.value)
