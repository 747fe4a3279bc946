"""The training reader: item contents against the factory's inputs, sampler, workers, speed."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from store_factory import labels_from_grasps7, make_store
from torch.utils.data import DataLoader, Dataset, get_worker_info

from acbins import se3
from acbins.bins import BinSpec
from acbins.data import ShardBatchSampler, ShardSampler, ViewDataset

G = 20


@pytest.fixture(scope="module")
def fs(tmp_path_factory):
    # objects 0, 1, 3 train, 2 test; object 0 view 3 has no points; object 4 pending
    p = tmp_path_factory.mktemp("data") / "s.zarr"
    return make_store(p, n_objects=5, pending=(4,), specs=("y8p4",))


def grasp_index(fs, i: int, v: int, pose_cam: np.ndarray) -> np.ndarray:
    """Which stored grasp each camera-frame pose (k, 4, 4) is."""
    cam = se3.inverse(fs.data[i]["camera_pose"][v]) @ fs.data[i]["pose"]  # (G, 4, 4)
    d = np.abs(pose_cam[:, None] - cam[None]).max(axis=(-1, -2))  # (k, G)
    assert (d.min(axis=1) < 1e-5).all(), "an item's grasp is none of the stored grasps"
    return d.argmin(axis=1)


def test_items_are_the_views_with_points_of_done_train_objects(fs):
    ds = ViewDataset(fs.path, spec=BinSpec(8, 4), split="train")
    # objects 0 (views 0-2; view 3 is empty), 1 and 3 (4 views each); 2 is test, 4 pending
    assert ds.items.tolist() == [[0, 0], [0, 1], [0, 2]] + [[1, v] for v in range(4)] + [
        [3, v] for v in range(4)
    ]
    assert len(ViewDataset(fs.path, split="test")) == 4
    assert len(ViewDataset(fs.path, split=None)) == 15
    assert len(ViewDataset(fs.path, split=None, objects=[1])) == 4
    assert len(ViewDataset(fs.path, split=None, min_points=60)) == 4  # 64 points: view 0 only


def test_item_is_centred_and_matches_the_store(fs):
    ds = ViewDataset(fs.path, spec=BinSpec(8, 4), k=8, split=None)
    for item in (0, 5, 14):
        x = ds[item]
        i, v = int(x["object"]), int(x["view"])
        d = fs.data[i]
        n = int(d["n_points"][v])
        assert int(x["n_points"]) == n and x["point_mask"].sum() == n
        pts = x["points"].numpy()
        assert pts.shape == (64, 3) and pts.dtype == np.float32
        np.testing.assert_allclose(pts[:n].mean(axis=0), 0, atol=1e-6)
        shift = x["shift"].numpy().astype(np.float64)
        np.testing.assert_allclose(shift, d["points"][v, :n].mean(axis=0), atol=1e-6)
        np.testing.assert_allclose(pts[:n] + shift, d["points"][v, :n], atol=1e-6)
        if n < 64:  # padding repeats valid points
            np.testing.assert_array_equal(pts[n:], pts[np.arange(n, 64) % n])
        np.testing.assert_allclose(x["camera_pose"].numpy(), d["camera_pose"][v], atol=1e-6)

        for key, want_success in (("pos", True), ("neg", False)):
            mask = x[f"{key}_mask"].numpy()
            poses = x[f"{key}_pose"].numpy().astype(np.float64)
            assert mask.sum() == min(8, int((d["success"] == want_success).sum()))
            un = poses[mask].copy()
            un[:, :3, 3] += shift  # undo the centring: back to the camera frame
            g = grasp_index(fs, i, v, un)
            assert len(set(g.tolist())) == len(g)  # distinct grasps
            assert (d["success"][g] == want_success).all()
            np.testing.assert_array_equal(
                poses[~mask], np.broadcast_to(np.eye(4), poses[~mask].shape)
            )
            flat = x[f"{key}_flat"].numpy()
            lab = fs.labels["y8p4"][i][v][g].astype(np.int64)
            np.testing.assert_array_equal(flat[mask], lab[:, 0] * 8 + lab[:, 1])
            assert (flat[~mask] == -1).all()
            if key == "pos":
                np.testing.assert_array_equal(x["pos_bin"].numpy()[mask], lab)
        all_lab = fs.labels["y8p4"][i][v][d["success"]].astype(np.int64)
        want = np.bincount(all_lab[:, 0] * 8 + all_lab[:, 1], minlength=32)
        np.testing.assert_array_equal(x["bin_counts"].numpy(), want)


def test_all_positives_when_k_is_large(fs):
    x = ViewDataset(fs.path, k=50, k_neg=3, split=None)[0]
    assert x["pos_pose"].shape == (50, 4, 4) and x["neg_pose"].shape == (3, 4, 4)
    assert int(x["pos_mask"].sum()) == 13 and int(x["neg_mask"].sum()) == 3  # (g + 0) % 3 != 0


def test_computed_labels_for_a_resolution_not_in_the_store(fs):
    ds = ViewDataset(fs.path, spec=BinSpec(16, 8), k=G, split=None)
    assert not ds.stored_labels
    x = ds[4]
    i, v = int(x["object"]), int(x["view"])
    mask = x["pos_mask"].numpy()
    un = x["pos_pose"].numpy()[mask].astype(np.float64)
    un[:, :3, 3] += x["shift"].numpy()
    g = grasp_index(fs, i, v, un)
    lab = labels_from_grasps7(fs.data[i]["grasps7"][v][g], BinSpec(16, 8)).astype(np.int64)
    np.testing.assert_array_equal(x["pos_bin"].numpy()[mask], lab)
    assert x["bin_counts"].shape == (128,)
    y = ViewDataset(fs.path, spec=None, split=None)[4]
    assert "pos_bin" not in y and "bin_counts" not in y and y["pos_pose"].shape == (64, 4, 4)


def test_draws_are_seeded_by_epoch(fs):
    ds = ViewDataset(fs.path, k=4, split=None)
    a = ds[3]["pos_pose"]
    assert torch.equal(a, ds[3]["pos_pose"])
    assert torch.equal(a, ViewDataset(fs.path, k=4, split=None)[3]["pos_pose"])
    ds.set_epoch(1)
    assert not torch.equal(a, ds[3]["pos_pose"])


def test_default_collate_batches(fs):
    ds = ViewDataset(fs.path, k=6, split=None)
    b = next(iter(DataLoader(ds, batch_size=5)))
    assert b["points"].shape == (5, 64, 3) and b["pos_pose"].shape == (5, 6, 4, 4)
    assert b["pos_bin"].shape == (5, 6, 2) and b["pos_bin"].dtype == torch.int64
    assert b["point_mask"].dtype == torch.bool and b["object"].tolist() == [0, 0, 0, 1, 1]


def test_consecutive_views_of_an_object_read_its_shard_once(fs, monkeypatch):
    ds = ViewDataset(fs.path, split=None, cache_objects=1)
    calls = []
    real = ds.store.views
    monkeypatch.setattr(ds.store, "views", lambda i, **kw: calls.append(i) or real(i, **kw))
    for k in ShardSampler(ds, seed=3):
        ds[k]
    assert sorted(calls) == [0, 1, 2, 3]  # each object once per epoch


def test_pickle_drops_the_cache(fs):
    ds = ViewDataset(fs.path, split=None)
    want = ds[2]
    ds2 = pickle.loads(pickle.dumps(ds))
    assert len(ds._cache) == 1 and len(ds2._cache) == 0
    assert all(torch.equal(want[k], v) for k, v in ds2[2].items())


def test_worker_processes_give_the_same_items(fs):
    ds = ViewDataset(fs.path, k=5, split=None)
    ds[0]  # the parent has opened arrays and cached an object before the workers fork
    s = ShardSampler(ds, seed=5)

    def run(workers):
        dl = DataLoader(ds, batch_size=3, sampler=s, num_workers=workers)
        return [b for b in dl]

    serial, parallel = run(0), run(2)
    assert len(serial) == len(parallel) == 5
    for a, b in zip(serial, parallel, strict=True):
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_sampler_keeps_objects_together(fs):
    ds = ViewDataset(fs.path, split=None)
    s = ShardSampler(ds, seed=0)
    order = list(s)
    assert sorted(order) == list(range(len(ds)))
    objs = ds.item_objects[order]
    assert (np.diff(objs) != 0).sum() == 3  # 4 objects, each one run
    s.set_epoch(1)
    assert list(s) != order and sorted(s) == sorted(order)
    s.set_epoch(0)
    assert list(s) == order
    assert list(ShardSampler(ds, shuffle=False)) == list(range(len(ds)))


@settings(max_examples=30, deadline=None)
@given(
    counts=st.lists(st.integers(1, 12), min_size=1, max_size=8),
    replicas=st.integers(1, 4),
    drop_last=st.booleans(),
    seed=st.integers(0, 1000),
)
def test_sampler_ranks(counts, replicas, drop_last, seed):
    objs = np.repeat(np.arange(len(counts)), counts)
    m = len(objs)
    blocks = [
        list(ShardSampler(objs, seed=seed, num_replicas=replicas, rank=r, drop_last=drop_last))
        for r in range(replicas)
    ]
    per = m // replicas if drop_last else -(-m // replicas)
    assert all(len(b) == per for b in blocks)
    seen = [i for b in blocks for i in b]
    if drop_last:
        assert len(set(seen)) == len(seen)
    else:
        assert set(seen) == set(range(m))
    # within each rank, an object's items form runs: at most one run per object plus a wrap
    for b in blocks:
        runs = 1 + int((np.diff(objs[b]) != 0).sum()) if b else 0
        assert runs <= len(set(objs[b].tolist())) + 1


def _stream_of(bs: ShardBatchSampler) -> dict[int, int]:
    """Item index -> the stream that holds it (asserting each item is in one stream)."""
    where: dict[int, int] = {}
    for s, items in enumerate(bs.streams()):
        for k in items.tolist():
            assert k not in where, f"item {k} in two streams"
            where[k] = s
    return where


@settings(max_examples=40, deadline=None)
@given(
    counts=st.lists(st.integers(1, 12), min_size=1, max_size=10),
    workers=st.integers(2, 4),
    batch=st.integers(1, 7),
    replicas=st.integers(1, 3),
    seed=st.integers(0, 1000),
)
def test_shard_batches_keep_workers_on_their_own_objects(counts, workers, batch, replicas, seed):
    objs = np.repeat(np.arange(len(counts)), counts)
    for rank in range(replicas):
        base = ShardSampler(objs, seed=seed, num_replicas=replicas, rank=rank)
        bs = ShardBatchSampler(base, batch, workers)
        batches = list(bs)
        assert len(bs) == len(batches)
        # every item of the sampler's epoch (its rank's block, padding included) exactly once
        assert sorted(k for b in batches for k in b) == sorted(base)
        assert all(1 <= len(b) <= batch for b in batches)
        where = _stream_of(bs)
        stream_objs = [set(objs[s].tolist()) for s in bs.streams()]
        assert sum(len(o) for o in stream_objs) == len(set().union(*stream_objs))  # disjoint
        # streams balance item counts: they differ by at most the largest object's share
        sizes = [len(s) for s in bs.streams()]
        assert max(sizes) - min(sizes) <= max(counts)
        # while every stream has batches left, batch i is stream i % W's (its worker's); after
        # that (a stream ran out) each batch is still from one stream, in that stream's order
        live = workers * min(-(-n // batch) for n in sizes)
        for i, b in enumerate(batches):
            owners = {where[k] for k in b}
            assert len(owners) == 1
            if i < live:
                assert owners == {i % workers}
        for s, items in enumerate(bs.streams()):
            mine = [k for b in batches if where[b[0]] == s for k in b]
            assert mine == items.tolist()


def test_shard_batches_with_one_worker_are_the_plain_order():
    objs = np.repeat(np.arange(6), [5, 1, 7, 3, 3, 2])
    base = ShardSampler(objs, seed=4)
    order = list(base)
    for workers in (0, 1):
        assert list(ShardBatchSampler(base, 4, workers)) == [
            order[k : k + 4] for k in range(0, len(order), 4)
        ]
        dropped = list(ShardBatchSampler(base, 4, workers, drop_last=True))
        assert dropped == [order[k : k + 4] for k in range(0, 20, 4)]


def test_shard_batches_are_seeded_by_epoch(fs):
    ds = ViewDataset(fs.path, split=None)
    a = ShardBatchSampler(ds, 2, 2, seed=7)
    first = list(a)
    assert list(a) == first == list(ShardBatchSampler(ShardSampler(ds, seed=7), 2, 2))
    a.set_epoch(1)
    assert list(a) != first
    assert sorted(k for b in a for k in b) == list(range(len(ds)))
    a.set_epoch(0)
    assert list(a) == first
    assert list(ShardBatchSampler(ds, 2, 2, seed=8)) != first


def test_shard_batches_drop_last_drops_each_streams_short_batch():
    objs = np.repeat(np.arange(4), [3, 3, 3, 3])  # two streams of 6 items
    bs = ShardBatchSampler(ShardSampler(objs, seed=1), 4, 2, drop_last=True)
    batches = list(bs)
    assert len(bs) == len(batches) == 2 and all(len(b) == 4 for b in batches)
    assert len(list(ShardBatchSampler(ShardSampler(objs, seed=1), 4, 2))) == 4


class _WithWorker(Dataset):
    """A dataset's items plus the id of the DataLoader worker that made them."""

    def __init__(self, ds: ViewDataset) -> None:
        self.ds = ds

    def __len__(self) -> int:
        return len(self.ds)

    def __getitem__(self, k: int) -> dict[str, torch.Tensor]:
        info = get_worker_info()
        return {**self.ds[k], "worker": torch.tensor(-1 if info is None else info.id)}


def test_two_workers_with_shard_batches_give_the_same_items(fs):
    ds = ViewDataset(fs.path, k=5, split=None)
    bs = ShardBatchSampler(ShardSampler(ds, seed=5), 2, 2)
    items = _WithWorker(ds)
    serial = list(DataLoader(items, batch_sampler=bs))
    parallel = list(DataLoader(items, batch_sampler=bs, num_workers=2))
    plain = list(DataLoader(items, batch_size=2, sampler=ShardSampler(ds, seed=5)))

    def keyed(batches):
        rows = []
        for b in batches:
            for j in range(len(b["object"])):
                rows.append(
                    (int(b["object"][j]), int(b["view"][j]), b["pos_pose"][j].numpy().tobytes())
                )
        return sorted(rows)

    # the same items (and the same grasps drawn) as without workers and as plain batching
    assert keyed(parallel) == keyed(serial) == keyed(plain) and len(keyed(plain)) == len(ds)
    assert len(parallel) == len(bs)
    for a, b in zip(serial, parallel, strict=True):  # the same batches, in the same order
        assert all(torch.equal(a[k], b[k]) for k in a if k != "worker")
    # the DataLoader deals batch i to worker i % 2, so each object is read by one worker
    workers_of: dict[int, set[int]] = {}
    for b in parallel:
        for o, w in zip(b["object"].tolist(), b["worker"].tolist(), strict=True):
            workers_of.setdefault(o, set()).add(w)
    assert sorted(workers_of) == [0, 1, 2, 3]
    # objects of 3, 4, 4 and 4 views: streams of 7 and 8 items, 4 batches each, so no tail
    assert sorted(len(s) for s in bs.streams()) == [7, 8]
    where = _stream_of(bs)
    for k, s in where.items():
        assert workers_of[int(ds.items[k, 0])] == {s}


def test_bad_arguments(fs):
    with pytest.raises(ValueError, match="k must be"):
        ViewDataset(fs.path, k=0)
    with pytest.raises(ValueError, match="rank"):
        ShardSampler(np.zeros(3), num_replicas=2, rank=2)
    with pytest.raises(ValueError, match="batch_size"):
        ShardBatchSampler(ShardSampler(np.zeros(3)), 0, 2)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_fast_rotations_and_flat_bins_equal_the_library(seed):
    from acbins.data import _flat, _rotations

    rng = np.random.default_rng(seed)
    q = rng.normal(size=(50, 4)) * rng.uniform(0.1, 10, (50, 1))
    np.testing.assert_allclose(_rotations(q), se3.matrix_from_quat(q), atol=1e-12)
    spec = BinSpec(int(rng.integers(1, 17)), int(rng.integers(1, 9)))
    lab = np.stack([rng.integers(0, spec.np, 30), rng.integers(0, spec.ny, 30)], -1)
    lab = lab.astype(np.uint8)
    assert np.array_equal(_flat(spec, lab), spec.flat(lab))
    lab[3] = 255  # an unwritten label
    with pytest.raises(ValueError, match="out of range"):
        _flat(spec, lab)
