"""acbins select / split / merge: every filter, the splits, merge's duplicates and refusals,
the lineage round trip, and `acbins validate` on every derived store (store_factory's known
numbers: object i's grasp g succeeds iff (g + i) % 3 != 0; view v has 64 - 7 v points, except
object 0's view 3, which has none)."""

from __future__ import annotations

import errno
import json
import os

import numpy as np
import pytest
from curate_helpers import assert_nothing_written, assert_valid
from store_factory import CATEGORIES, make_store, object_entry
from typer.testing import CliRunner

import acbins.store as S
from acbins.bins import BinSpec
from acbins.cli.app import app
from acbins.curate import select as sel
from acbins.curate.errors import CurateError
from acbins.curate.operations import SelectFilters, merge_stores, select_store, split_store
from acbins.curate.split import split_by_category, split_by_object
from acbins.store.errors import StoreWriteError
from acbins.store.lineage import store_identity
from acbins.store.lock import lock_path
from acbins.store.schema import parse_version
from acbins.store.validate import validate

runner = CliRunner()


def _same_object(a: S.Store, i: int, b: S.Store, j: int) -> None:
    assert a.objects.id[i] == b.objects.id[j]
    va, vb = a.views(i), b.views(j)
    for x, y in zip(va, vb, strict=True):
        np.testing.assert_array_equal(x, y)
    for x, y in zip(a.grasps(i), b.grasps(j), strict=True):
        np.testing.assert_array_equal(x, y)
    for spec in b.label_specs():
        np.testing.assert_array_equal(a.labels(spec, i), b.labels(spec, j))


@pytest.fixture
def store(tmp_path):
    # 6 objects of 5 categories; object 4 failed, object 5 never rendered
    return make_store(tmp_path / "a.zarr", n_objects=6, failed=(4,), pending=(5,),
                      specs=("y8p4", "y4p2"))


# --- the filters, one by one ------------------------------------------------------------------


def test_select_by_id_and_glob_links_shards(store, tmp_path):
    ids = [e.id for e in store.objects]
    out = tmp_path / "s.zarr"
    s = select_store(store.path, out, SelectFilters(ids=[ids[2], "Mug_*"]))
    new, old = S.open(out), store.open()
    want = sorted({2} | {i for i, e in enumerate(store.objects) if e.category == "Mug"})
    assert new.objects.id.tolist() == [ids[i] for i in want]  # Mug: objects 0 and 5
    assert s.rewritten == 0 and s.copied == 0 and s.linked > 0
    # object 2 is new index 1; its shards are the parent's files, not copies
    a = old.path / "views/points/c/2/0/0"
    b = new.path / "views/points/c/1/0/0"
    assert os.path.samefile(a, b)
    _same_object(old, 2, new, 1)
    assert new.done.tolist() == [True, True, False]  # object 5 (a Mug) was never rendered
    assert_valid(out)


def test_malformed_glob_and_unmatched_id_are_refused(store, tmp_path):
    out = tmp_path / "s.zarr"
    for bad, msg in (("Mug_[ab", "never closed"), ("Mug]", "opens nothing"),
                     ("Nope_*", "matches no object")):
        with pytest.raises(CurateError, match=msg):
            select_store(store.path, out, SelectFilters(ids=[bad]))
        assert_nothing_written(out)


def test_select_by_category_and_split(store, tmp_path):
    s1 = select_store(store.path, tmp_path / "c.zarr", SelectFilters(categories=["Bowl", "Can"]))
    assert S.open(s1.path).objects.category.tolist() == ["Bowl", "Can"]
    with pytest.raises(CurateError, match="unknown categories"):
        select_store(store.path, tmp_path / "x.zarr", SelectFilters(categories=["Chair"]))
    s2 = select_store(store.path, tmp_path / "t.zarr", SelectFilters(split="test"))
    table = S.open(s2.path).objects
    assert table.id.tolist() == [e.id for e in store.objects if e.split == "test"]
    assert set(table.split.tolist()) == {"test"}
    for p in (s1.path, s2.path):
        assert_valid(p)


def test_select_exclude_failed_keeps_pending(store, tmp_path):
    s = select_store(store.path, tmp_path / "f.zarr", SelectFilters(exclude_failed=True))
    new = S.open(s.path)
    assert new.objects.id.tolist() == [e.id for i, e in enumerate(store.objects) if i != 4]
    assert new.failures == {}
    assert new.done.tolist() == [True] * 4 + [False]
    # without the filter the failure record travels with its object, re-indexed
    s = select_store(store.path, tmp_path / "g.zarr", SelectFilters(split="train"))
    new = S.open(s.path)
    k = new.objects.index(store.objects[4].id)
    assert new.failures[k].id == store.objects[4].id and new.failures[k].index == k
    assert_valid(tmp_path / "f.zarr")
    assert_valid(tmp_path / "g.zarr")


def test_select_min_points_empties_views_in_a_rewrite(store, tmp_path):
    out = tmp_path / "p.zarr"
    s = select_store(store.path, out, SelectFilters(min_points=55))  # views 0 (64), 1 (57)
    new, old = S.open(out), store.open()
    assert new.n_objects == 4 and new.done.all()  # the failed and the pending one: no views
    assert s.rewritten == 4
    for j in range(4):
        v_new, v_old = new.views(j), old.views(j)
        np.testing.assert_array_equal(v_new.n_points, [64, 57, 0, 0])
        np.testing.assert_array_equal(v_new.points[:2], v_old.points[:2])
        assert not v_new.points[2:].any()
        np.testing.assert_array_equal(v_new.camera_pose, v_old.camera_pose)
        np.testing.assert_array_equal(v_new.grasps7, v_old.grasps7)
        assert not os.path.samefile(old.path / f"views/points/c/{j}/0/0",
                                    new.path / f"views/points/c/{j}/0/0")
    np.testing.assert_array_equal(old.views(1).n_points, [64, 57, 50, 43])  # parent untouched
    assert_valid(out)
    assert s.step.counts_after.views_with_points == 8


def test_bins_with_success_by_hand():
    spec = BinSpec(8, 4)
    labels = np.array(
        [[[0, 0], [0, 0], [1, 2], [3, 7]], [[0, 0], [0, 1], [0, 1], [255, 255]]], dtype=np.uint8
    )
    success = np.array([True, False, True, True])
    # view 0: bins 0, 10, 31 hold a success; view 1: bins 0 and 1 (g3 is unlabelled)
    np.testing.assert_array_equal(sel.bins_with_success(labels, success, spec), [3, 2])


def test_select_min_bins(store, tmp_path):
    old = store.open()
    spec = BinSpec(4, 2)
    # the threshold between the smallest and largest per-view count, counted independently
    counts = {}
    for i in np.flatnonzero(old.done):
        lab, ok = old.labels("y4p2", int(i)), old.grasps(int(i)).success
        counts[int(i)] = [len({int(p) * 4 + int(y) for p, y in lab[v][ok]}) for v in range(4)]
    k = max(max(c) for c in counts.values())
    out = tmp_path / "b.zarr"
    select_store(store.path, out, SelectFilters(min_bins=k, bins=spec))
    new = S.open(out)
    keep = {i: np.array(c) >= k for i, c in counts.items() if max(c) >= k}
    assert new.objects.id.tolist() == [old.objects.id[i] for i in keep]
    for j, (i, m) in enumerate(keep.items()):
        n = np.where(m, old.views(i).n_points, 0)
        np.testing.assert_array_equal(new.views(j).n_points, n)
    assert_valid(out)
    with pytest.raises(CurateError, match="no labels y16p8"):
        gt = SelectFilters(min_bins=1, bins=BinSpec(16, 8))
        select_store(store.path, tmp_path / "c.zarr", gt)


def test_select_success_range(store, tmp_path):
    # success fractions (G = 20): objects 0, 2, 3: 13/20 (7 failures), object 1: 14/20
    out = tmp_path / "r.zarr"
    select_store(store.path, out, SelectFilters(success=(0.66, 1.0)))
    assert S.open(out).objects.id.tolist() == [store.objects[1].id]
    assert_valid(out)
    with pytest.raises(CurateError, match="0 <= lo <= hi <= 1"):
        select_store(store.path, tmp_path / "x.zarr", SelectFilters(success=(0.8, 0.2)))


def test_filters_combine_and_keeping_nothing_is_refused(store, tmp_path):
    out = tmp_path / "n.zarr"
    with pytest.raises(CurateError, match="keep no object"):
        select_store(store.path, out, SelectFilters(categories=["Mug"], success=(0.9, 1.0)))
    assert_nothing_written(out)
    r = runner.invoke(app, ["select", str(store.path), "--out", str(out), "--category", "Mug",
                            "--success", "0.9,1"])
    assert r.exit_code == 2 and "keep no object" in r.output
    assert_nothing_written(out)


def test_existing_output_is_refused(store, tmp_path):
    out = tmp_path / "exists"
    out.mkdir()
    r = runner.invoke(app, ["select", str(store.path), "--out", str(out), "--split", "train"])
    assert r.exit_code == 2 and "exists" in r.output
    assert list(out.iterdir()) == []
    r = runner.invoke(app, ["select", str(store.path), "--out", str(store.path / "inner")])
    assert r.exit_code == 2 and "outside the input" in r.output


def test_copy_when_links_are_refused(store, tmp_path, monkeypatch):
    def no_link(src, dst):
        raise OSError(errno.EXDEV, "Invalid cross-device link", src)

    monkeypatch.setattr(os, "link", no_link)
    s = select_store(store.path, tmp_path / "c.zarr", SelectFilters(split="train"))
    assert s.linked == 0 and s.copied > 0
    assert_valid(s.path)
    _same_object(store.open(), 0, S.open(s.path), 0)


def test_full_disk_leaves_nothing(store, tmp_path, monkeypatch):
    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device", dst)

    monkeypatch.setattr(os, "link", full)
    out = tmp_path / "full.zarr"
    with pytest.raises(StoreWriteError, match="nothing is left"):
        select_store(store.path, out, SelectFilters(split="train"))
    assert_nothing_written(out)


# --- split ------------------------------------------------------------------------------------


def test_split_by_object_is_deterministic_and_order_free():
    ids = [f"obj{i:03d}" for i in range(50)]
    a = split_by_object(ids, 0.2, seed=3)
    assert (a == "test").sum() == 10
    np.testing.assert_array_equal(a, split_by_object(ids, 0.2, seed=3))
    perm = np.random.default_rng(0).permutation(50)
    np.testing.assert_array_equal(split_by_object([ids[i] for i in perm], 0.2, 3), a[perm])
    assert not np.array_equal(a, split_by_object(ids, 0.2, seed=4))
    with pytest.raises(CurateError, match="strictly between"):
        split_by_object(ids, 1.0, seed=0)


@pytest.mark.parametrize("seed", range(6))
def test_split_by_category_is_disjoint(seed):
    rng = np.random.default_rng(seed)
    cats = rng.choice([f"C{k}" for k in range(9)], size=200).tolist()
    s = split_by_category(cats, 0.2, seed)
    cats = np.array(cats)
    test, train = set(cats[s == "test"]), set(cats[s == "train"])
    assert test and train and not test & train
    assert abs((s == "test").mean() - 0.2) < 0.15
    np.testing.assert_array_equal(s, split_by_category(cats.tolist(), 0.2, seed))
    with pytest.raises(CurateError, match="at least 2 categories"):
        split_by_category(["Mug"] * 5, 0.2, seed)


def test_split_store_new_and_in_place(tmp_path):
    fs = make_store(tmp_path / "a.zarr", n_objects=10)
    out = tmp_path / "s.zarr"
    split_store(fs.path, test=0.4, by="category", seed=1, out=out)
    new = S.open(out)
    cats = new.objects.category
    test = set(cats[new.objects.split == "test"].tolist())
    train = set(cats[new.objects.split == "train"].tolist())
    assert test and train and not test & train and test | train == set(CATEGORIES)
    assert_valid(out)
    # in place: the same store path, a new split, one more lineage step
    before = store_identity(out)
    split_store(out, test=0.5, by="object", seed=2)
    again = S.open(out)
    assert (again.objects.split == "test").sum() == 5
    steps = again.attrs.lineage
    assert [s.operation for s in steps] == ["split", "split"]
    assert steps[1].parents[0].path == str(out) and steps[1].parents[0].sha256 == before
    assert steps[1].options == {"test": 0.5, "by": "object", "seed": 2, "in_place": True}
    assert_valid(out)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert not lock_path(out).exists()  # the writer lock was taken and released
    r = runner.invoke(app, ["split", str(out), "--test", "0.2", "--by", "shape"])
    assert r.exit_code == 2 and "--by must be one of" in r.output
    # the command says which objects went to the test split
    r = runner.invoke(app, ["split", str(out), "--test", "0.3", "--seed", "4"],
                      env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    now = S.open(out).objects
    held = [str(i) for i, sp in zip(now.id, now.split, strict=True) if str(sp) == "test"]
    assert f"test split: {len(held)} objects of {len(now)}" in r.output
    assert all(f"  {i}" in r.output for i in held)


# --- merge ------------------------------------------------------------------------------------


def test_merge_keeps_duplicates_once_and_common_labels(store, tmp_path):
    b = make_store(tmp_path / "b.zarr", n_objects=8, specs=("y8p4",))
    out = tmp_path / "m.zarr"
    r = runner.invoke(app, ["merge", str(store.path), str(b.path), "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    new, sa, sb = S.open(out), store.open(), b.open()
    # a's 0-5 are b's 0-5 (same id, mesh, scale): kept once; b's done copy of 4 and 5 wins
    assert new.objects.id.tolist() == [object_entry(i).id for i in range(8)]
    assert new.done.all() and new.failures == {}
    dups = [n for n in summary["notes"] if n.startswith("duplicate")]
    assert len(dups) == 6
    assert any(str(b.path) in n and object_entry(0).id in n for n in dups)
    assert new.label_specs() == ["y8p4"]
    assert any("labels y4p2 dropped" in n for n in summary["notes"])
    _same_object(sa, 0, new, 0)
    _same_object(sb, 4, new, 4)
    _same_object(sb, 7, new, 7)
    assert_valid(out)
    step = new.attrs.lineage[-1]
    assert step.operation == "merge" and len(step.parents) == 2
    assert step.counts_before.objects == 14 and step.counts_after.objects == 8


def test_merge_refuses_other_settings_and_versions(store, tmp_path):
    b = make_store(tmp_path / "b.zarr", n_objects=2, n_views=5)
    out = tmp_path / "m.zarr"
    with pytest.raises(CurateError, match=r"settings\.views is 5"):
        merge_stores([store.path, b.path], out)
    c = make_store(tmp_path / "c.zarr", n_objects=2)
    doc = json.loads((c.path / "zarr.json").read_text())
    major, minor, _ = parse_version(S.FORMAT_VERSION)
    older = f"{major}.{minor - 1}.0"
    doc["attributes"]["format_version"] = older
    (c.path / "zarr.json").write_text(json.dumps(doc))
    r = runner.invoke(app, ["merge", str(store.path), str(c.path), "--out", str(out)])
    assert r.exit_code == 2 and f"format_version is '{older}'" in r.output
    assert_nothing_written(out)


def test_merge_refuses_one_id_for_two_objects(store, tmp_path):
    e = object_entry(1)
    other = tmp_path / "o.zarr"
    S.create_store(other, settings={"views": 4, "grasps": 20, "points": 64},
                   objects=[(e.id, e.category, "f" * 64, e.split, e.scale)])
    with pytest.raises(CurateError, match="names a different object"):
        merge_stores([store.path, other], tmp_path / "m.zarr")
    assert_nothing_written(tmp_path / "m.zarr")


# --- lineage ----------------------------------------------------------------------------------


def test_lineage_round_trip_stats_and_validate(store, tmp_path):
    a = select_store(store.path, tmp_path / "sa.zarr", SelectFilters(exclude_failed=True)).path
    b = split_store(a, test=0.5, by="object", seed=0, out=tmp_path / "b.zarr").path
    other = make_store(tmp_path / "o.zarr", n_objects=9, specs=("y8p4", "y4p2"))
    c = merge_stores([b, other.path], tmp_path / "c.zarr").path
    attrs = S.load_attrs(c)
    assert [s.operation for s in attrs.lineage] == ["select", "split", "merge"]
    sel_step, split_step, merge_step = attrs.lineage
    assert sel_step.parents[0].path == str(store.path)
    assert sel_step.parents[0].sha256 == store_identity(store.path)
    assert sel_step.options == {"exclude_failed": True}
    assert sel_step.counts_before.objects == 6 and sel_step.counts_after.objects == 5
    assert split_step.parents[0].sha256 == store_identity(a)
    assert [p.path for p in merge_step.parents] == [str(b), str(other.path)]
    assert merge_step.code_version and merge_step.time <= attrs.created
    # round trip through the schema models
    again = S.RootAttrs.model_validate(json.loads(attrs.model_dump_json()))
    assert again == attrs
    stats = runner.invoke(app, ["stats", str(c), "--json"])
    assert stats.exit_code == 0
    assert [s["operation"] for s in json.loads(stats.stdout)["lineage"]] == [
        "select", "split", "merge"]
    text = runner.invoke(app, ["stats", str(c)]).output
    assert "lineage (3 steps)" in text and "merge" in text
    assert_valid(c)
    # a lineage that does not describe the store is a defect
    doc = json.loads((c / "zarr.json").read_text())
    doc["attributes"]["lineage"][-1]["counts_after"]["done"] += 1
    (c / "zarr.json").write_text(json.dumps(doc))
    defects = [str(d) for d in validate(c)]
    assert any("counts_after" in d for d in defects), defects
    doc["attributes"]["lineage"][-1]["counts_after"]["done"] -= 1
    doc["attributes"]["lineage"][-1]["counts_before"]["objects"] += 1
    (c / "zarr.json").write_text(json.dumps(doc))
    defects = [str(d) for d in validate(c)]
    assert any("summed counts" in d for d in defects), defects


def test_rendered_store_has_no_lineage(store):
    assert store.open().attrs.lineage is None
    assert validate(store.path) == []


@pytest.mark.cluster
def test_select_and_merge_on_the_dask_engine(store, tmp_path, client):
    from acbins.pipeline.engine import client_mapper

    mapper = client_mapper(client, "curate-test")
    out = tmp_path / "p.zarr"
    s = select_store(store.path, out, SelectFilters(min_points=55), mapper=mapper)
    assert s.rewritten == 4
    local = select_store(store.path, tmp_path / "q.zarr", SelectFilters(min_points=55))
    for j in range(4):
        _same_object(S.open(local.path), j, S.open(out), j)
    assert_valid(out)


def test_newer_minor_lineage_fields_are_dropped_on_read(store, tmp_path):
    out = select_store(store.path, tmp_path / "n.zarr", SelectFilters(split="train")).path
    doc = json.loads((out / "zarr.json").read_text())
    major, minor, _ = parse_version(S.FORMAT_VERSION)
    doc["attributes"]["format_version"] = f"{major}.{minor + 1}.0"
    step = doc["attributes"]["lineage"][0]
    step["added_later"] = 1
    step["parents"][0]["added_later"] = 2
    (out / "zarr.json").write_text(json.dumps(doc))
    attrs = S.load_attrs(out)
    assert attrs.lineage[0].parents[0].path == str(store.path)


def test_rewriting_the_parent_leaves_a_linked_store_unchanged(store, tmp_path):
    out = select_store(store.path, tmp_path / "l.zarr", SelectFilters(split="train")).path
    before = S.open(out).views(0)
    d = dict(store.data[1])
    # object 0 now holds object 1's arrays in the parent
    S.write_object(store.path, 0, S.ObjectData(**d))
    np.testing.assert_array_equal(store.open().views(0).points, d["points"].astype(np.float32))
    for x, y in zip(S.open(out).views(0), before, strict=True):
        np.testing.assert_array_equal(x, y)
    assert_valid(out)


def test_uncommitted_shards_are_not_linked(store, tmp_path):
    # the pending object 5 gets a label shard but no label done-record (a labeller killed
    # between the two): the derived store must not share that file
    lab = np.zeros((4, 20, 2), np.uint8)
    from acbins.store.shards import ShardFile

    ShardFile.open(store.path, "labels/y8p4").write((5, 0, 0), lab, atomic=False)
    out = select_store(store.path, tmp_path / "u.zarr", SelectFilters(ids=["Mug_*"])).path
    assert not (out / "labels/y8p4/c/1/0/0").exists()  # object 5 is the second Mug
    assert (out / "labels/y8p4/c/0/0/0").exists()
    assert_valid(out)


@pytest.mark.cluster
def test_cli_workers_run_a_local_cluster(store, tmp_path):
    a, b = tmp_path / "w.zarr", tmp_path / "l.zarr"
    r = runner.invoke(app, ["select", str(store.path), "--out", str(a), "--min-points", "55",
                            "--workers", "2", "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["rewritten"] == 4
    r = runner.invoke(app, ["select", str(store.path), "--out", str(b), "--min-points", "55"])
    assert r.exit_code == 0, r.output
    for j in range(4):
        _same_object(S.open(b), j, S.open(a), j)
    assert_valid(a)


def test_in_place_split_on_a_full_disk_leaves_the_store_as_it_was(store, tmp_path, monkeypatch):
    before = store_identity(store.path)
    split_before = store.open().objects.split.tolist()

    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device", dst)

    monkeypatch.setattr(os, "link", full)
    with pytest.raises(StoreWriteError):
        split_store(store.path, test=0.5, by="object", seed=9)
    assert store_identity(store.path) == before
    assert store.open().objects.split.tolist() == split_before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.zarr"]
    assert_valid(store.path)
