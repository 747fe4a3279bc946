"""acbins export: WebDataset tars read back by `webdataset`, Parquet read back by `pyarrow` and
by Hugging Face `datasets`, each compared with the store view by view."""

from __future__ import annotations

import gc
import json
import tarfile
import warnings

import numpy as np
import pytest
from store_factory import make_store
from typer.testing import CliRunner

from acbins.cli.app import app
from acbins.curate.errors import CurateError
from acbins.curate.export import export_store
from acbins.store.lineage import store_identity

runner = CliRunner()
SPECS = ("y8p4", "y4p2")


@pytest.fixture
def store(tmp_path):
    # 5 objects, object 3 failed; object 0's view 3 has no points
    return make_store(tmp_path / "a.zarr", n_objects=5, failed=(3,), specs=SPECS)


def _expected(st):
    """(object, view) -> the store's sample, for views with points of done objects."""
    out = {}
    for i in np.flatnonzero(st.done):
        v, g = st.views(int(i)), st.grasps(int(i))
        for k in range(st.n_views):
            n = int(v.n_points[k])
            if n:
                out[(int(i), k)] = {
                    "points": v.points[k, :n],
                    "camera_pose": v.camera_pose[k],
                    "grasps": v.grasps7[k],
                    "success": g.success,
                    **{f"labels_{s}": st.labels(s, int(i))[k] for s in SPECS},
                    "id": str(st.objects.id[i]),
                    "category": str(st.objects.category[i]),
                    "split": str(st.objects.split[i]),
                }
    return out


def test_webdataset_read_back_by_webdataset(store, tmp_path):
    import webdataset as wds

    out = tmp_path / "wds"
    s = export_store(store.path, out, format="webdataset", objects_per_shard=2)
    st = store.open()
    want = _expected(st)
    # train: objects 0, 1, 4 in 2 shards; test: object 2 in 1 shard
    assert s.views == len(want) == 4 * 4 - 1 and s.shards == 3
    assert s.files == ["train/shard-000000.tar", "train/shard-000001.tar",
                       "test/shard-000000.tar"]
    assert s.patterns == {"train": "train/shard-{000000..000001}.tar",
                          "test": "test/shard-000000.tar"}
    index = json.loads((out / "index.json").read_text())
    assert index["splits"]["train"]["pattern"] == s.patterns["train"]
    assert index["splits"]["test"] == {"pattern": "test/shard-000000.tar", "shards": 1,
                                       "objects": 1, "views": 4}
    assert index["store_sha256"] == store_identity(store.path)
    assert sum(sh["views"] for sh in index["shards"]) == s.views
    urls = [str(out / f) for f in s.files]
    per_view = 5 + len(SPECS)  # points, camera_pose, grasps, success, json, one per labels
    with tarfile.open(urls[0]) as tf:  # the stdlib checks every header's checksum
        names = tf.getnames()
    assert len(names) == index["shards"][0]["views"] * per_view
    assert names[:2] == ["000000_000.points.npy", "000000_000.camera_pose.npy"]
    with warnings.catch_warnings():
        # webdataset 1.0 leaves closing its tar streams to the garbage collector
        warnings.simplefilter("ignore", ResourceWarning)
        # the printed patterns name exactly the shards that exist
        samples = [x for sp in ("train", "test")
                   for x in wds.WebDataset(str(out / s.patterns[sp]), shardshuffle=False).decode()]
        gc.collect()
    seen = set()
    for x in samples:
        meta = x["json"]
        key = (meta["object_index"], meta["view"])
        assert x["__key__"] == f"{key[0]:06d}_{key[1]:03d}"
        e = want[key]
        assert (meta["object_id"], meta["category"], meta["split"]) == (
            e["id"], e["category"], e["split"])
        assert x["__url__"].endswith(f"/{e['split']}/" + x["__url__"].rsplit("/", 1)[1])
        assert meta["n_points"] == len(e["points"])
        for name in ("points", "camera_pose", "grasps", "success",
                     *(f"labels_{sp}" for sp in SPECS)):
            got = x[f"{name}.npy"]
            assert got.dtype == e[name].dtype, name
            np.testing.assert_array_equal(got, e[name], err_msg=name)
        seen.add(key)
    assert seen == set(want)


def test_parquet_read_back_by_pyarrow_and_datasets(store, tmp_path):
    import datasets
    import pyarrow.parquet as pq

    out = tmp_path / "pq"
    s = export_store(store.path, out, format="parquet", objects_per_shard=3)
    want = _expected(store.open())
    files = [str(out / f) for f in s.files]
    table = pq.read_table(files[0]).to_pylist() + pq.read_table(files[1]).to_pylist()
    assert len(table) == len(want) == s.views
    for row in table:
        e = want[(row["object_index"], row["view"])]
        assert row["object_id"] == e["id"] and row["category"] == e["category"]
        np.testing.assert_array_equal(np.array(row["points"], np.float32), e["points"])
        np.testing.assert_array_equal(np.array(row["camera_pose"], np.float32), e["camera_pose"])
        np.testing.assert_array_equal(np.array(row["grasps"], np.float32), e["grasps"])
        np.testing.assert_array_equal(np.array(row["success"]), e["success"])
    # the dataset card's configs give datasets one split per folder
    card = (out / "README.md").read_text()
    assert card.startswith("---\nconfigs:") and "path: test/*.parquet" in card
    assert "CC BY-NC 4.0" in card and "camera_pose" in card and "metres" in card
    n_seen = 0
    for split in ("train", "test"):
        ds = datasets.load_dataset(
            str(out), split=split, cache_dir=str(tmp_path / "hf-cache")
        ).with_format("numpy")
        assert {str(x) for x in ds["split"]} == {split}
        for row in ds:
            e = want[(int(row["object_index"]), int(row["view"]))]
            assert row["object_id"] == e["id"]
            np.testing.assert_array_equal(np.stack(row["points"]), e["points"])
            np.testing.assert_array_equal(np.stack(row["camera_pose"]), e["camera_pose"])
            np.testing.assert_array_equal(np.stack(row["grasps"]), e["grasps"])
            for sp in SPECS:
                np.testing.assert_array_equal(np.stack(row[f"labels_{sp}"]), e[f"labels_{sp}"])
            n_seen += 1
    assert n_seen == len(want)


def test_export_one_resolution_and_empty_views_from_the_cli(store, tmp_path):
    import pyarrow.parquet as pq

    out = tmp_path / "one"
    r = runner.invoke(app, ["export", str(store.path), "--format", "parquet", "--out", str(out),
                            "--ny", "4", "--np", "2", "--include-empty", "--json"])
    assert r.exit_code == 0, r.output
    t = pq.read_table(out / "train" / "shard-000000.parquet")
    assert [c for c in t.column_names if c.startswith("labels_")] == ["labels_y4p2"]
    assert t.num_rows == 3 * 4  # objects 0, 1, 4 of train, the empty view too
    assert pq.read_table(out / "test" / "shard-000000.parquet").num_rows == 4
    assert json.loads(r.stdout)["views"] == 16
    assert json.loads(r.stdout)["patterns"] == {
        "train": "train/shard-000000.parquet", "test": "test/shard-000000.parquet"}


def test_export_refusals_write_nothing(store, tmp_path):
    out = tmp_path / "x"
    for args, msg in (
        (["--format", "csv"], "--format must be one of"),
        (["--format", "webdataset", "--ny", "16", "--np", "8"], "no labels"),
    ):
        r = runner.invoke(app, ["export", str(store.path), *args, "--out", str(out)])
        assert r.exit_code == 2 and msg in r.output, r.output
        assert not out.exists()
    out.mkdir()
    with pytest.raises(CurateError, match="exists"):
        export_store(store.path, out, format="webdataset")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.zarr", "x"]  # no partial export


def test_full_disk_leaves_no_export(store, tmp_path, monkeypatch):
    import errno

    from acbins.curate import export as ex
    from acbins.store.errors import StoreWriteError

    def full(st, task, path):
        path.write_bytes(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(ex, "_webdataset_shard", full)
    with pytest.raises(StoreWriteError, match="partial export was removed"):
        export_store(store.path, tmp_path / "w", format="webdataset")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.zarr"]


@pytest.mark.cluster
def test_export_on_the_dask_engine_equals_this_process(store, tmp_path, client):
    from acbins.pipeline.engine import client_mapper

    a = export_store(store.path, tmp_path / "a", format="webdataset", objects_per_shard=1,
                     mapper=client_mapper(client, "export-test"))
    b = export_store(store.path, tmp_path / "b", format="webdataset", objects_per_shard=1)
    assert a.files == b.files and a.views == b.views
    for f in a.files:  # tars are reproducible byte for byte (mtime 0, fixed order)
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
