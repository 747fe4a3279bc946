"""acbins select's grasp filter (--judges A,B --disagree exclude|keep): the re-selection of an
object's G grasps from the kept ones, the rewrite of only that object's per-grasp shards (with
the done-records' hashes and file digests), the refusals, and the parents' store lock held by
select, split, merge and export.

The source is written by hand beside a store_factory store: object i's grasp file holds 4 G
rows; at the rows grasps/source_index names, FleX gives the store's grasps/success and
``mujoco`` disagrees with FleX on the stored slots in ``DISAGREE[i]`` (object 2: all of them,
object 3: none)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np
import pytest
from curate_helpers import assert_nothing_written, assert_valid
from store_factory import make_store
from typer.testing import CliRunner

import acbins.store as S
from acbins.bins import BinSpec
from acbins.cli.app import app
from acbins.curate import select as sel
from acbins.curate.errors import CurateError
from acbins.curate.export import export_store
from acbins.curate.operations import SelectFilters, merge_stores, select_store, split_store
from acbins.label_kernel import compute_labels
from acbins.sources.acronym import write_grasp_file
from acbins.store.errors import StoreLocked
from acbins.store.lock import lock_path, store_lock
from acbins.store.table import read_column

runner = CliRunner()
G = 20
DISAGREE = {0: set(range(0, G, 4)), 1: {1, 2, 3}, 2: set(range(G)), 3: set()}


def _write_source(root: Path, fs) -> Path:
    """The grasp files of ``fs``'s objects (see the module docstring); returns ``root``."""
    rng = np.random.default_rng(7)
    (root / "meshes").mkdir(parents=True)
    (root / "meshes/sphere.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    for i, e in enumerate(fs.objects):
        d = fs.data[i]
        n = 4 * G
        T = np.tile(np.eye(4), (n, 1, 1))
        T[:, :3, 3] = rng.uniform(-0.05, 0.05, (n, 3))
        flex = rng.random(n) < 0.5
        rows = np.asarray(d["source_index"])
        flex[rows] = d["success"]
        mujoco = flex.copy()
        for g in DISAGREE[i]:
            mujoco[rows[g]] = ~mujoco[rows[g]]
        p = write_grasp_file(root / "grasps" / f"{e.id}.h5", T, flex, "meshes/sphere.obj", e.scale)
        with h5py.File(p, "a") as f:
            f["grasps/qualities/mujoco/object_in_gripper"] = mujoco.astype(np.int8)
    return root


def _set_source(store: Path, source: Path, n_files: int) -> None:
    doc = json.loads((store / "zarr.json").read_text())
    doc["attributes"]["source"] = {
        "path": str(source), "n_files": n_files, "content_sha256": "0" * 64, "kind": "acronym"
    }
    (store / "zarr.json").write_text(json.dumps(doc))


@pytest.fixture
def judged(tmp_path):
    fs = make_store(tmp_path / "a.zarr", n_objects=4, n_grasps=G, specs=("y8p4", "y4p2"))
    src = _write_source(tmp_path / "src", fs)
    _set_source(fs.path, src, 4)
    return fs


def _source_index(st: S.Store, i: int) -> np.ndarray:
    return read_column(st.path, "grasps/source_index").reshape(st.n_objects, st.n_grasps)[i]


def _check_reselected(old: S.Store, i: int, new: S.Store, j: int, rows_wanted: set[int]) -> None:
    """Object ``j`` of ``new`` holds G grasps of parent object ``i``, exactly the stored slots
    whose source rows are ``rows_wanted``, each repeated as evenly as G allows, with every
    per-grasp array (and the labels) those slots' values."""
    og, ng = old.grasps(i), new.grasps(j)
    si_old, si_new = _source_index(old, i), _source_index(new, j)
    assert si_new.shape == (G,)
    assert set(si_new.tolist()) == rows_wanted
    counts = np.unique(si_new, return_counts=True)[1]
    assert counts.max() - counts.min() <= 1  # every kept grasp once before any twice
    slot = {int(r): k for k, r in enumerate(si_old)}  # the factory's rows are distinct
    slots = np.array([slot[int(r)] for r in si_new])
    np.testing.assert_array_equal(ng.pose, og.pose[slots])
    np.testing.assert_array_equal(ng.success, og.success[slots])
    vo, vn = old.views(i), new.views(j)
    np.testing.assert_array_equal(vn.grasps7, vo.grasps7[:, slots])
    np.testing.assert_array_equal(vn.points, vo.points)
    np.testing.assert_array_equal(vn.camera_pose, vo.camera_pose)
    for spec in new.label_specs():
        lab = new.labels(spec, j)
        np.testing.assert_array_equal(lab, old.labels(spec, i)[:, slots])
        np.testing.assert_array_equal(lab, compute_labels(vn.grasps7, BinSpec.parse(spec)))


def test_resample_grasps_counts_repeats_once_and_fills_evenly():
    rng = np.random.default_rng(0)
    si = np.array([0, 1, 2, 0, 1, 2])  # a source of 3 grasps filled to G = 6
    kept = np.array([True, False, True, True, False, True])
    got = sel.resample_grasps(kept, si, 6, rng)
    # rows 0 and 2 (slots 0 and 2; slots 3 and 5 repeat them): each 3 times, both in each pair
    assert sorted(got.tolist()) == [0, 0, 0, 2, 2, 2]
    assert {int(x) for x in got[:2]} == {0, 2} and {int(x) for x in got[2:4]} == {0, 2}
    # all distinct slots kept: unchanged; unrecorded rows (-1) count as distinct
    np.testing.assert_array_equal(sel.resample_grasps(np.ones(4, bool), None, 4, rng), range(4))
    got = sel.resample_grasps(np.array([1, 1, 0, 0], bool), np.full(4, -1), 4, rng)
    assert sorted(got.tolist()) == [0, 0, 1, 1]
    with pytest.raises(ValueError, match="no grasp"):
        sel.resample_grasps(np.zeros(4, bool), None, 4, rng)


def test_judges_exclude_reselects_agreeing_grasps(judged, tmp_path):
    old = judged.open()
    out = tmp_path / "agree.zarr"
    r = runner.invoke(app, ["select", str(judged.path), "--out", str(out), "--judges",
                            "flex,mujoco", "--disagree", "exclude", "--json"])
    assert r.exit_code == 0, r.output
    new = S.open(out)
    # object 2: every grasp disagrees, dropped; object 3: all agree, linked unchanged
    assert new.objects.id.tolist() == [old.objects.id[i] for i in (0, 1, 3)]
    assert json.loads(r.stdout)["rewritten"] == 2
    for j, i in enumerate((0, 1, 3)):
        rows = np.asarray(judged.data[i]["source_index"])
        want = {int(rows[g]) for g in range(G) if g not in DISAGREE[i]}
        _check_reselected(old, i, new, j, want)
    # only the rewritten object's per-grasp shards are new files; its views are links
    same = os.path.samefile
    assert same(old.path / "views/points/c/0/0/0", new.path / "views/points/c/0/0/0")
    assert not same(old.path / "grasps/pose/c/0/0/0/0", new.path / "grasps/pose/c/0/0/0/0")
    assert not same(old.path / "labels/y8p4/c/1/0/0", new.path / "labels/y8p4/c/1/0/0")
    assert same(old.path / "grasps/pose/c/3/0/0/0", new.path / "grasps/pose/c/2/0/0/0")
    step = new.attrs.lineage[-1]
    assert step.options == {"judges": ["flex", "mujoco"], "disagree": "exclude"}
    assert any("grasp filter" in n and "2 objects" in n for n in step.notes)
    assert_valid(out)
    r = runner.invoke(app, ["validate", str(out)])
    assert r.exit_code == 0, r.output
    # deterministic: the same command gives the same grasps
    again = select_store(judged.path, tmp_path / "again.zarr",
                         SelectFilters(judges=("flex", "mujoco"), disagree="exclude"))
    for j in range(3):
        np.testing.assert_array_equal(_source_index(S.open(again.path), j),
                                      _source_index(new, j))


def test_judges_keep_disagreeing_grasps_only(judged, tmp_path):
    old = judged.open()
    out = tmp_path / "disagree.zarr"
    s = select_store(judged.path, out, SelectFilters(judges=("flex", "mujoco"), disagree="keep"))
    new = S.open(out)
    assert new.objects.id.tolist() == [old.objects.id[i] for i in (0, 1, 2)]  # 3: none
    assert s.rewritten == 2  # object 2 keeps all its grasps: linked
    for j, i in enumerate((0, 1, 2)):
        rows = np.asarray(judged.data[i]["source_index"])
        _check_reselected(old, i, new, j, {int(rows[g]) for g in DISAGREE[i]})
    assert_valid(out)
    # combined with an object filter: only those objects' files are read
    s = select_store(judged.path, tmp_path / "one.zarr",
                     SelectFilters(ids=[old.objects.id[1]], judges=("flex", "mujoco"),
                                   disagree="keep"))
    assert S.open(s.path).n_objects == 1 and s.rewritten == 1
    assert_valid(s.path)


def test_judges_with_a_view_filter_rewrite_both_in_one_object(judged, tmp_path):
    old = judged.open()
    out = tmp_path / "both.zarr"
    s = select_store(judged.path, out, SelectFilters(min_points=55, judges=("flex", "mujoco"),
                                                     disagree="exclude"))
    new = S.open(out)
    assert new.objects.id.tolist() == [old.objects.id[i] for i in (0, 1, 3)]
    assert s.rewritten == 3  # 0 and 1: grasps and views; 3: views only
    for j, i in enumerate((0, 1, 3)):
        np.testing.assert_array_equal(new.views(j).n_points, [64, 57, 0, 0])
        slots = [int(np.flatnonzero(_source_index(old, i) == r)[0])
                 for r in _source_index(new, j)]
        np.testing.assert_array_equal(new.views(j).grasps7, old.views(i).grasps7[:, slots])
        np.testing.assert_array_equal(new.views(j).points[:2], old.views(i).points[:2])
    assert sorted(set(slots)) == list(range(G))  # object 3: every grasp kept, in place
    assert_valid(out)


def test_judges_need_source_rows(tmp_path):
    fs = make_store(tmp_path / "old.zarr", n_objects=2, source_index=False)
    _set_source(fs.path, tmp_path, 2)
    (tmp_path / "grasps").mkdir()
    for e in fs.objects:
        write_grasp_file(tmp_path / "grasps" / f"{e.id}.h5", np.tile(np.eye(4), (3, 1, 1)),
                         np.ones(3, bool), "meshes/m.obj", e.scale)
    with pytest.raises(CurateError, match="no recorded grasps/source_index"):
        select_store(fs.path, tmp_path / "x.zarr",
                     SelectFilters(judges=("flex", "mujoco"), disagree="keep"))
    assert_nothing_written(tmp_path / "x.zarr")


def test_judges_refusals(judged, tmp_path):
    out = tmp_path / "x.zarr"

    def refused(args, msg):
        r = runner.invoke(app, ["select", str(judged.path), "--out", str(out), *args])
        assert r.exit_code == 2, r.output
        assert msg in r.output, r.output
        assert_nothing_written(out)

    refused(["--judges", "flex,physx", "--disagree", "keep"], "no quality 'physx'")
    refused(["--judges", "flex", "--disagree", "keep"], "two or more distinct")
    refused(["--judges", "flex,mujoco", "--disagree", "maybe"], "--disagree must be one of")
    refused(["--judges", "flex,mujoco"], "go together")
    # a source changed since the render: FleX no longer gives the store's labels
    f = tmp_path / "src" / "grasps" / f"{judged.objects[1].id}.h5"
    row = int(judged.data[1]["source_index"][0])
    with h5py.File(f, "a") as h:
        lab = h["grasps/qualities/flex/object_in_gripper"]
        lab[row] = 1 - lab[row]
    refused(["--judges", "flex,mujoco", "--disagree", "keep"], "changed since the render")
    # the source folder gone
    os.rename(tmp_path / "src", tmp_path / "moved")
    refused(["--judges", "flex,mujoco", "--disagree", "exclude"], "is not reachable")
    # a store without a source (merged from several)
    plain = make_store(tmp_path / "p.zarr", n_objects=2)
    with pytest.raises(CurateError, match="records no single source"):
        select_store(plain.path, out, SelectFilters(judges=("flex", "mujoco"), disagree="keep"))


def test_curation_takes_the_parents_lock(judged, tmp_path):
    other = make_store(tmp_path / "b.zarr", n_objects=3)
    with store_lock(judged.path):
        with pytest.raises(StoreLocked, match="in use"):
            select_store(judged.path, tmp_path / "s.zarr", SelectFilters(split="train"))
        with pytest.raises(StoreLocked):
            merge_stores([other.path, judged.path], tmp_path / "m.zarr")
        with pytest.raises(StoreLocked):
            split_store(judged.path, test=0.5, by="object", seed=0, out=tmp_path / "t.zarr")
        with pytest.raises(StoreLocked):
            export_store(judged.path, tmp_path / "e", format="webdataset")
        r = runner.invoke(app, ["select", str(judged.path), "--out", str(tmp_path / "c.zarr"),
                                "--split", "train"])
        assert r.exit_code == 2 and "in use" in r.output
        for name in ("s.zarr", "m.zarr", "t.zarr", "e", "c.zarr"):
            assert_nothing_written(tmp_path / name)
    # released: the same calls run, and leave no lock behind
    select_store(judged.path, tmp_path / "s.zarr", SelectFilters(split="train"))
    merge_stores([other.path, judged.path], tmp_path / "m.zarr")
    export_store(judged.path, tmp_path / "e", format="webdataset")
    assert not lock_path(judged.path).exists() and not lock_path(other.path).exists()
    assert_valid(tmp_path / "m.zarr")


@pytest.mark.cluster
def test_judges_on_a_rendered_store(client, tmp_path):
    """End to end: a rendered store (30 source grasps filled to G = 40 by repeats) of a source
    with a second quality, labelled, then select --judges on the Dask engine: the kept grasps
    are exactly the stored ones on which FleX and mujoco agree, and the store validates."""
    from pipeline_helpers import make_source

    from acbins.pipeline.engine import client_mapper
    from acbins.pipeline.label import run_label
    from acbins.pipeline.render import run_render
    from acbins.sources.acronym import read_grasp_file, read_quality

    src = make_source(tmp_path / "src", n_grasps=30)
    rng = np.random.default_rng(1)
    for f in sorted((src / "grasps").glob("*.h5")):
        flex = read_grasp_file(f).success
        with h5py.File(f, "a") as h:
            flip = rng.random(flex.size) < 0.3
            h["grasps/qualities/mujoco/object_in_gripper"] = (flex ^ flip).astype(np.int8)
    store = tmp_path / "r.zarr"
    settings = dict(views=3, grasps=40, points=64, width=64, height=64, seed=2)
    assert run_render(src, store, settings, client=client).done == 3
    run_label(store, 4, 2, client=client)
    out = tmp_path / "agree.zarr"
    select_store(store, out, SelectFilters(judges=("flex", "mujoco"), disagree="exclude"),
                 mapper=client_mapper(client, "judges-test"))
    old, new = S.open(store), S.open(out)
    files = {p.name[:-3]: p for p in (src / "grasps").glob("*.h5")}
    for j in range(new.n_objects):
        i = old.objects.index(new.objects.id[j])
        gf = read_grasp_file(files[str(new.objects.id[j])])
        agree = read_quality(gf, "flex") == read_quality(gf, "mujoco")
        si_old, si_new = _source_index(old, i), _source_index(new, j)
        assert len(set(si_old.tolist())) == 30  # the render repeated 10 of them
        assert set(si_new.tolist()) == {int(r) for r in si_old if agree[r]}
        np.testing.assert_array_equal(new.grasps(j).success, gf.success[si_new])
        np.testing.assert_array_equal(new.labels("y4p2", j),
                                      compute_labels(new.views(j).grasps7, BinSpec(4, 2)))
    assert_valid(out)
