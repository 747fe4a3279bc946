"""Fault injection, the store: flipped, truncated and deleted files are errors naming the file,
never data; a resumed render redoes an object whose files are broken; stats and validate say
which object is broken. A store of the format before checksums (1.2) still reads.

Each test copies one rendered, labelled store and damages the copy the way a disk, a power cut
or a user would: bytes flipped in place (size unchanged), a shard cut short, a shard or an
array's ``zarr.json`` deleted.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from faults_helpers import run_main
from pipeline_helpers import make_source
from reliability_helpers import assert_same_store
from store_factory import make_store

import acbins.store as S
from acbins.pipeline.label import run_label
from acbins.pipeline.render import VERIFY_NEWEST, run_render
from acbins.store import integrity, layout
from acbins.store.schema import CHECKSUM_SINCE, FORMAT_VERSION, parse_version
from acbins.store.shards import ShardFile
from acbins.store.stats import compute_stats
from acbins.store.validate import validate

SETTINGS = dict(views=4, grasps=20, points=48, width=64, height=64, backend="raycast", seed=5)


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    return make_source(tmp_path_factory.mktemp("src") / "src", n_grasps=24)


@pytest.fixture(scope="module")
def reference(client, source, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "ref.zarr"
    assert run_render(source, out, SETTINGS, client=client).done == 3
    assert run_label(out, 8, 4, workers=1).labelled == 3
    return out


@pytest.fixture
def store(reference, tmp_path) -> Path:
    out = tmp_path / "s.zarr"
    shutil.copytree(reference, out)
    return out


def flip(path: Path, offset: int = 40, n: int = 8) -> None:
    """Flip ``n`` bytes of ``path`` in place from ``offset`` (its size does not change)."""
    b = bytearray(path.read_bytes())
    for k in range(n):
        b[offset + k] ^= 0xFF
    path.write_bytes(bytes(b))


def shard(store: Path, name: str, index: int) -> Path:
    if name.startswith("labels/"):
        return integrity.shard_file(store, name, index, 3)
    return integrity.data_shard_paths(store, index, [name])[name]


# --- every chunk is checked ----------------------------------------------------------------------
def test_the_format_checksums_every_chunk_of_every_array(store):
    assert parse_version(FORMAT_VERSION)[:2] >= CHECKSUM_SINCE
    for meta in store.rglob("zarr.json"):
        doc = json.loads(meta.read_text())
        if doc.get("node_type") != "array":
            continue
        inner = doc["codecs"][0]["configuration"]["codecs"]
        assert inner[-1]["name"] == "crc32c", meta


@pytest.mark.parametrize("name", ["views/grasps", "grasps/pose", "views/points", "labels/y8p4"])
def test_flipped_bytes_are_an_error_naming_the_file_on_every_read_path(store, name):
    f = shard(store, name, 1)
    flip(f)
    st = S.open(store)
    read = {
        "views/grasps": lambda: st.views(1),
        "grasps/pose": lambda: st.grasps(1),
        "views/points": lambda: st.views(1),
        "labels/y8p4": lambda: st.labels("y8p4", 1),
    }[name]
    with pytest.raises(S.StoreError, match="checksum") as e:
        read()  # through acbins.store.shards
    assert str(f) in str(e.value)
    if name.startswith("views/"):
        with pytest.raises(S.StoreError, match="checksum") as e:
            st.view(1, 0)  # through zarr's own crc32c codec
        assert str(f) in str(e.value)
    st.views(0), st.grasps(2)  # the other objects read as before


def test_label_fails_the_corrupt_object_naming_the_file_and_labels_the_rest(store):
    f = shard(store, "views/grasps", 2)
    flip(f, offset=100)
    s = run_label(store, 16, 8, workers=1)
    assert s.labelled == 2 and [x.index for x in s.failed] == [2], s.failed
    assert str(f) in s.failed[0].error and "checksum" in s.failed[0].error
    assert S.done_indices(store, "y16p8") == [0, 1]


def test_validate_names_a_flipped_and_a_truncated_shard_without_a_traceback(store, capsys):
    flip(shard(store, "views/grasps", 0))
    t = shard(store, "views/points", 1)
    t.write_bytes(t.read_bytes()[:50])
    code, text = run_main(capsys, "validate", store)
    assert code != 0 and "Traceback" not in text and "4 defects" in text, text
    defects = validate(store)
    by_object = {d.index for d in defects}
    assert by_object == {0, 1}, defects
    assert any(str(t) in d.what and "50 bytes" in d.what for d in defects)
    assert any("checksum" in d.what for d in defects if d.index == 0)


# --- a resumed render does not trust a broken done-record ----------------------------------------
@pytest.mark.parametrize("fault", ["truncated", "deleted", "flipped"])
def test_a_resumed_render_redoes_an_object_whose_files_are_broken(
    store, reference, source, client, fault
):
    f = shard(store, "views/points", 1)
    if fault == "truncated":
        f.write_bytes(f.read_bytes()[:-7])
    elif fault == "deleted":
        f.unlink()
    else:  # found by crc32c: object 1 is among the newest records (3 < VERIFY_NEWEST)
        assert VERIFY_NEWEST >= 3
        flip(f, offset=20)
    s = run_render(source, store, SETTINGS, client=client)
    summary = json.dumps(s.as_dict())
    assert [r.index for r in s.redone] == [1] and s.done == 1 and s.skipped == 2, summary
    assert str(f) in s.redone[0].error
    assert validate(store) == [] or all("labels" in d.where for d in validate(store))
    assert_same_store(reference, store, skip=("labels/y8p4",))


def test_a_deleted_array_metadata_stops_render_and_stats_warns(store, source, client, capsys):
    (store / "views" / "points" / "zarr.json").unlink()
    with pytest.raises(S.StoreError, match=r"views/points/zarr\.json missing"):
        run_render(source, store, SETTINGS, client=client)
    s = compute_stats(S.open(store))
    assert [b["index"] for b in s["broken"]] == [0, 1, 2]
    assert all("views/points/zarr.json" in b["problem"] for b in s["broken"])
    code, text = run_main(capsys, "stats", store)
    assert code == 0 and text.count("is done but broken") == 3, text
    assert any("missing" in d.what for d in validate(store))


def test_stats_warns_on_a_broken_object_and_leaves_it_out(store, capsys):
    f = shard(store, "grasps/success", 2)
    flip(f, offset=0, n=4)
    s = compute_stats(S.open(store))
    assert [b["index"] for b in s["broken"]] == [2] and str(f) in s["broken"][0]["problem"]
    assert s["grasps"]["total"] == 2 * SETTINGS["grasps"]  # objects 0 and 1 only
    t = shard(store, "views/grasps", 0)
    t.write_bytes(t.read_bytes()[:100])  # a size the record does not list
    assert [b["index"] for b in compute_stats(S.open(store))["broken"]] == [0, 2]


def test_the_record_lists_fsynced_files_that_match_the_disk(store):
    rec = S.records.get(store, layout.record_key(layout.DONE, 0), S.DoneRecord)
    assert set(rec.files) >= {"grasps/pose", "views/grasps", "views/camera_pose"}
    for name, (size, crc) in rec.files.items():
        f = shard(store, name, 0)
        assert f.stat().st_size == size and integrity.file_crc32c(f) == crc
    assert integrity.check_files(store, rec, deep=True) is None


# --- the format before checksums -----------------------------------------------------------------
def test_a_store_of_the_format_before_checksums_still_reads(tmp_path, monkeypatch):
    monkeypatch.setattr(layout.ArraySpec, "compressors", property(lambda s: (s.compressor,)))
    fs = make_store(tmp_path / "old.zarr", n_objects=2)
    monkeypatch.undo()
    root = fs.path / "zarr.json"
    doc = json.loads(root.read_text())
    doc["attributes"]["format_version"] = "1.2.0"
    root.write_text(json.dumps(doc))
    for rec_file in (fs.path / "done").glob("0*/zarr.json"):  # 1.2 records list no files
        d = json.loads(rec_file.read_text())
        d["attributes"].pop("files", None)
        rec_file.write_text(json.dumps(d))
    sf = ShardFile.open(fs.path, "views/grasps")
    assert sf is not None and not sf.checksum
    st = S.open(fs.path)
    np.testing.assert_array_equal(st.views(1).grasps7, fs.data[1]["grasps7"].astype("f4"))
    np.testing.assert_array_equal(st.view(1, 2).grasps7, fs.data[1]["grasps7"][2].astype("f4"))
    assert validate(fs.path) == []
    assert integrity.verify_done(fs.path, [0, 1], newest=2) == {}
    shard(fs.path, "views/grasps", 1).unlink()  # a pre-1.3 record: the never-fill shards
    assert list(integrity.verify_done(fs.path, [0, 1])) == [1]
    doc["attributes"]["format_version"] = FORMAT_VERSION  # claims 1.3 without the checksums
    root.write_text(json.dumps(doc))
    missing = [d.where for d in validate(fs.path) if "no crc32c checksum" in d.what]
    assert "views/grasps" in missing and "objects/id" in missing
