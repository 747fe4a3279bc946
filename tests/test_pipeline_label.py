import math

import numpy as np
import pytest
import zarr
from hypothesis import given, settings
from hypothesis import strategies as st
from store_factory import make_store
from zarr.storage import LocalStore

import acbins.store as S
from acbins import conventions, se3
from acbins.bins import BinSpec
from acbins.label_kernel import compute_labels
from acbins.pipeline.label import LABEL_ATTRS, LabelError, run_label
from acbins.store import StoreError, StoreLocked, store_lock


def reference_labels(g7: np.ndarray, spec: BinSpec) -> np.ndarray:
    return spec.label_poses(se3.pose_from_7(g7))


def grasps7_of_approaches(a: np.ndarray) -> np.ndarray:
    """float32 poses (..., 7) whose approach (third column) is ``a``, rolled randomly."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    helper = np.where(np.abs(a[..., :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    x = np.cross(helper, a)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    R = np.stack([x, np.cross(a, x), a], axis=-1)
    q = se3.quat_from_matrix(R)
    return np.concatenate([np.zeros((*a.shape[:-1], 3)), q], axis=-1).astype(np.float32)


SPECS = st.builds(BinSpec, st.integers(1, 255), st.integers(1, 255))


@settings(max_examples=40, deadline=None)
@given(SPECS, st.integers(0, 2**32 - 1))
def test_labels_equal_binspec_on_random_grasps(spec, seed):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(300, 4)) * rng.uniform(0.5, 2.0, size=(300, 1))  # not unit
    g7 = np.concatenate([rng.normal(size=(300, 3)), q], axis=1).astype(np.float32)
    assert np.array_equal(compute_labels(g7, spec), reference_labels(g7, spec))


@settings(max_examples=40, deadline=None)
@given(st.builds(BinSpec, st.integers(1, 64), st.integers(1, 64)))
def test_labels_equal_binspec_on_bin_edges_poles_and_the_seam(spec):
    # approaches exactly on pitch/yaw bin edges (as far as float32 allows), at the poles and
    # just either side of the 0 / 2pi seam
    pitch = np.linspace(0.0, math.pi, 2 * spec.np + 1)
    yaw = np.linspace(0.0, 2 * math.pi, 2 * spec.ny + 1)
    P, Y = np.meshgrid(pitch, yaw)
    a = np.stack([np.sin(P) * np.cos(Y), np.sin(P) * np.sin(Y), np.cos(P)], -1).reshape(-1, 3)
    special = np.array(
        [[0, 0, 1], [0, 0, -1], [1, -1e-9, 0], [1, 1e-9, 0], [-1, -1e-12, 0], [1, -1e-20, 1e-3]],
        dtype=np.float64,
    )
    g7 = grasps7_of_approaches(np.concatenate([a, special]))
    g7 = g7.reshape(1, -1, 7)
    got = compute_labels(g7, spec)
    assert got.shape == (*g7.shape[:-1], 2) and got.dtype == np.uint8
    assert np.array_equal(got, reference_labels(g7, spec))


def test_bad_quaternions_are_refused():
    with pytest.raises(ValueError, match="quaternion"):
        compute_labels(np.zeros((2, 7), np.float32), BinSpec(8, 4))
    with pytest.raises(ValueError, match="shape"):
        compute_labels(np.zeros((2, 6), np.float32), BinSpec(8, 4))


def stored_reference(path, spec: BinSpec, index: int) -> np.ndarray:
    st = S.open(path)
    return reference_labels(st.views(index).grasps7, spec)


def test_labels_every_object_and_record_the_spec(tmp_path):
    fs = make_store(tmp_path / "s.zarr", n_objects=3, specs=())
    s = run_label(fs.path, 8, 4, workers=2)
    assert (s.labelled, s.skipped, s.labels, s.engine) == (3, 0, 3 * 4 * 20, "threads")
    assert s.exit_code == 0 and s.labels_per_s > 0
    st = S.open(fs.path)
    assert st.label_specs() == ["y8p4"] and st.labels_done("y8p4").all()
    for i in range(3):
        assert np.array_equal(st.labels("y8p4", i), stored_reference(fs.path, BinSpec(8, 4), i))
    spec = st.label_spec("y8p4")
    assert (spec.n_yaw, spec.n_pitch, spec.yaw_convention) == (8, 4, conventions.YAW_CONVENTION)
    assert spec.attrs == {"from": "views/grasps"}  # resolution and conventions: once, above
    assert (spec.pitch, spec.yaw, spec.bin_index) == (
        conventions.PITCH_DEFINITION, conventions.YAW_DEFINITION, conventions.BIN_INDEX
    )


def test_several_resolutions_side_by_side_and_engines_agree(tmp_path):
    fs = make_store(tmp_path / "s.zarr", n_objects=3, specs=())
    run_label(fs.path, 8, 4, workers=1)
    run_label(fs.path, 16, 8, workers=2)
    st = S.open(fs.path)
    assert st.label_specs() == ["y16p8", "y8p4"]
    for i in range(3):
        assert np.array_equal(st.labels("y16p8", i), stored_reference(fs.path, BinSpec(16, 8), i))
    other = make_store(tmp_path / "t.zarr", n_objects=3, specs=())
    from distributed import Client, LocalCluster

    with (
        LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0")
        as cluster,
        Client(cluster) as c,
    ):
        s = run_label(other.path, 16, 8, client=c)
    assert s.engine == "dask" and s.labelled == 3
    for i in range(3):
        assert np.array_equal(S.open(other.path).labels("y16p8", i), st.labels("y16p8", i))


def test_rerun_is_a_noop_and_overwrite_labels_again(tmp_path):
    fs = make_store(tmp_path / "s.zarr", n_objects=2, specs=())
    run_label(fs.path, 4, 2)
    again = run_label(fs.path, 4, 2)
    assert (again.labelled, again.skipped, again.labels) == (0, 2, 0)
    # a damaged shard is left alone without overwrite, repaired with it
    arr = zarr.open_array(LocalStore(fs.path), path="labels/y4p2", mode="r+")
    arr[:4] = 0
    run_label(fs.path, 4, 2)
    assert not S.open(fs.path).labels("y4p2", 0).any()
    redo = run_label(fs.path, 4, 2, overwrite=True)
    assert (redo.labelled, redo.skipped) == (2, 0)
    want = stored_reference(fs.path, BinSpec(4, 2), 0)
    assert np.array_equal(S.open(fs.path).labels("y4p2", 0), want)


@pytest.mark.parametrize(
    ("ny", "np_", "match"),
    [(0, 4, "yaw"), (8, 0, "pitch"), (256, 4, "255"), (8, 300, "255"), (True, 4, "integer")],
)
def test_bad_specs_are_refused(tmp_path, ny, np_, match):
    fs = make_store(tmp_path / "s.zarr", n_objects=1, specs=())
    with pytest.raises(LabelError, match=match):
        run_label(fs.path, ny, np_)
    assert S.open(fs.path).label_specs() == []


def test_not_a_store_and_missing_objects_are_refused(tmp_path):
    with pytest.raises(StoreError, match=r"zarr\.json missing"):
        run_label(tmp_path, 8, 4)
    fs = make_store(tmp_path / "s.zarr", n_objects=4, specs=(), pending=(1, 3))
    with pytest.raises(LabelError, match=r"2 of 4 objects are not rendered yet \(indices 1, 3\)"):
        run_label(fs.path, 8, 4)


def test_failed_objects_are_skipped(tmp_path):
    fs = make_store(tmp_path / "s.zarr", n_objects=3, specs=(), failed=(1,))
    s = run_label(fs.path, 8, 4)
    assert (s.labelled, s.not_rendered) == (2, 1)
    assert S.open(fs.path).labels_done("y8p4").tolist() == [True, False, True]


def test_a_store_in_use_is_refused(tmp_path):
    fs = make_store(tmp_path / "s.zarr", n_objects=1, specs=())
    with store_lock(fs.path), pytest.raises(StoreLocked):
        run_label(fs.path, 8, 4)


# --- the float32 path and its float64 fallback ------------------------------------------------


def _near_edges(spec: BinSpec, n: int, rng: np.random.Generator) -> np.ndarray:
    """float32 poses (n, 7) whose approaches lie on or within 1e-9..1e-3 rad of bin edges
    (poles and the seam included), quaternions of random sign and length."""
    jitter = 10.0 ** rng.uniform(-9, -3, (2, n)) * rng.normal(size=(2, n))
    P = np.clip(rng.integers(0, spec.np + 1, n) * math.pi / spec.np + jitter[0], 0, math.pi)
    Y = rng.integers(0, spec.ny + 1, n) * 2 * math.pi / spec.ny + jitter[1]
    a = np.stack([np.sin(P) * np.cos(Y), np.sin(P) * np.sin(Y), np.cos(P)], -1)
    g7 = grasps7_of_approaches(a).astype(np.float64)
    g7[:, 3:] *= rng.choice([-1.0, 1.0], (n, 1)) * rng.uniform(0.3, 3.0, (n, 1))
    return g7.astype(np.float32)


@settings(max_examples=25, deadline=None)
@given(SPECS, st.integers(0, 2**32 - 1))
def test_float32_labels_are_trusted_only_where_float64_agrees(spec, seed):
    from acbins.label_kernel import _fast_block, compute_labels_exact

    rng = np.random.default_rng(seed)
    q = rng.normal(size=(2000, 4)) * 10.0 ** rng.uniform(-3, 3, (2000, 1))
    g7 = np.concatenate([np.concatenate([np.zeros((2000, 3)), q], 1).astype(np.float32),
                         _near_edges(spec, 2000, rng)])
    fast = np.empty((len(g7), 2), np.uint8)
    unsure = np.empty(len(g7), bool)
    _fast_block(g7, spec, fast, unsure)
    exact = compute_labels_exact(g7, spec)
    wrong = (fast != exact).any(axis=1)
    assert not (wrong & ~unsure).any(), "a float32 label was trusted but is wrong"
    assert unsure[:2000].mean() < 0.05  # random approaches rarely need float64
    assert np.array_equal(exact, reference_labels(g7, spec))
    assert np.array_equal(compute_labels(g7, spec), exact)


def test_extreme_quaternions_fall_back_to_float64():
    # |q|^2 over- or underflows float32 here, float64 labels them as BinSpec does
    rng = np.random.default_rng(4)
    q = rng.normal(size=(40, 4))
    q[:10] *= 1e25
    q[10:20] *= 1e-25
    g7 = np.concatenate([np.zeros((40, 3)), q], 1).astype(np.float32)
    spec = BinSpec(16, 8)
    assert np.array_equal(compute_labels(g7, spec), reference_labels(g7, spec))
    # float64 poses (not representable in float32) are labelled as BinSpec labels them too
    g64 = np.concatenate([np.zeros((2000, 3)), rng.normal(size=(2000, 4))], 1)
    g64 = np.concatenate([g64, _near_edges(spec, 2000, rng) + rng.normal(size=(2000, 7)) * 1e-9])
    assert np.array_equal(compute_labels(g64, spec), reference_labels(g64, spec))
    for bad in (np.nan, np.inf):
        g = g7.copy()
        g[7, 5] = bad
        with pytest.raises(ValueError, match="quaternion"):
            compute_labels(g, spec)


def test_labels_of_more_grasps_than_a_block():
    from acbins.label_kernel import BLOCK

    rng = np.random.default_rng(5)
    g7 = np.concatenate([np.zeros((BLOCK + 123, 3)), rng.normal(size=(BLOCK + 123, 4))], 1)
    g7 = g7.astype(np.float32).reshape(-1, 1, 7)
    got = compute_labels(g7, BinSpec(8, 4))
    assert got.shape == (BLOCK + 123, 1, 2)
    assert np.array_equal(got, reference_labels(g7, BinSpec(8, 4)))


# --- engines, failures, layout ----------------------------------------------------------------


def test_process_engine_labels_what_the_threads_do(tmp_path):
    fs = make_store(tmp_path / "s.zarr", n_objects=3, specs=())
    s = run_label(fs.path, 8, 4, workers=2, engine="processes")
    assert (s.engine, s.workers, s.labelled, s.exit_code) == ("processes", 2, 3, 0)
    st = S.open(fs.path)
    for i in range(3):
        assert np.array_equal(st.labels("y8p4", i), stored_reference(fs.path, BinSpec(8, 4), i))
        assert S.load_attrs(fs.path) and st.labels_done("y8p4")[i]


def test_auto_labels_a_small_store_in_this_process_one_thread_per_core(tmp_path):
    from acbins.pipeline.engine import default_workers

    fs = make_store(tmp_path / "s.zarr", n_objects=2, specs=())
    s = run_label(fs.path, 4, 4)
    n = default_workers()
    assert (s.engine, s.workers) == ("serial" if n == 1 else "threads", n)
    assert run_label(fs.path, 4, 2, workers=1).engine == "serial"
    with pytest.raises(ValueError, match="engine"):
        run_label(fs.path, 4, 4, engine="gpu")


def test_a_label_failure_is_recorded_and_the_rest_labelled(tmp_path):
    fs = make_store(tmp_path / "s.zarr", n_objects=3, specs=())
    arr = zarr.open_array(LocalStore(fs.path), path="views/grasps", mode="r+")
    g = arr[4:8]
    g[1, 2, 3:] = 0.0  # object 1: a zero quaternion
    arr[4:8] = g
    s = run_label(fs.path, 8, 4)
    assert s.labelled == 2 and s.exit_code == 3
    (f,) = s.failed
    assert (f.index, f.id, f.stage) == (1, fs.objects[1].id, "label")
    assert "quaternion" in f.error
    st = S.open(fs.path)
    assert st.labels_done("y8p4").tolist() == [True, False, True]
    assert sorted(st.label_failures("y8p4")) == [1]


def test_labels_are_one_lz4_chunk_per_shard(tmp_path):
    import json

    fs = make_store(tmp_path / "s.zarr", n_objects=2, specs=())
    run_label(fs.path, 8, 4)
    for name, shard in (("labels/y8p4", [4, 20, 2]), ("views/grasps", [4, 20, 7])):
        meta = json.loads((fs.path / name / "zarr.json").read_text())
        (sharding,) = meta["codecs"]
        assert meta["chunk_grid"]["configuration"]["chunk_shape"] == shard
        cfg = sharding["configuration"]
        assert cfg["chunk_shape"] == shard, name  # one chunk in the shard
        blosc = next(c for c in cfg["codecs"] if c["name"] == "blosc")["configuration"]
        assert (blosc["cname"], blosc["shuffle"]) == ("lz4", "bitshuffle"), name
    assert S.load_attrs(fs.path).format_version == S.FORMAT_VERSION == "1.3.0"


def test_label_writer_writes_many_objects_with_their_ids(tmp_path):
    from acbins.store.label_writer import LabelWriter

    fs = make_store(tmp_path / "s.zarr", n_objects=3, specs=())
    S.create_labels(fs.path, BinSpec(4, 2))
    w = LabelWriter(fs.path, BinSpec(4, 2), ids=[o.id for o in fs.objects])
    lab = np.zeros((4, 20, 2), np.uint8)
    lab[..., 1] = 3
    for i in (2, 0):
        rec = w.write(i, lab)
        assert (rec.index, rec.id, rec.spec, rec.stage) == (i, fs.objects[i].id, "y4p2", "label")
    assert S.done_indices(fs.path, "y4p2") == [0, 2]
    assert np.array_equal(S.open(fs.path).labels("y4p2", 2), lab)
    with pytest.raises(StoreError, match="c_pitch must be in"):
        w.write(1, lab + 4)


@pytest.fixture
def file_size_limit():
    """Limit the size of files this process writes (RLIMIT_FSIZE): writes past it fail with
    EFBIG, as a full disk fails them with ENOSPC (Python ignores SIGXFSZ)."""
    import resource

    old = resource.getrlimit(resource.RLIMIT_FSIZE)

    def set_limit(n: int) -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (n, old[1]))

    yield set_limit
    resource.setrlimit(resource.RLIMIT_FSIZE, old)


@pytest.mark.parametrize("engine", ["threads", "serial"])
def test_a_store_that_cannot_be_written_stops_the_run_and_it_resumes(
    tmp_path, file_size_limit, engine
):
    # shards of 500 random grasps' labels are a few kB; done-records under 1 kB
    fs = make_store(tmp_path / "s.zarr", n_objects=4, n_grasps=500, specs=())
    want = {i: compute_labels(S.open(fs.path).views(i).grasps7, BinSpec(8, 4)) for i in range(4)}
    S.create_labels(fs.path, BinSpec(8, 4), LABEL_ATTRS)  # its zarr.json is 2 kB
    file_size_limit(1500)
    with pytest.raises(S.StoreWriteError, match="cannot be written") as e:
        run_label(fs.path, 8, 4, engine="threads", workers=2 if engine == "threads" else 1)
    file_size_limit(2**40)
    assert str(fs.path) in str(e.value) and "File too large" in str(e.value)
    st = S.open(fs.path)
    assert not st.labels_done("y8p4").any()
    s = run_label(fs.path, 8, 4)  # the same command again, with room
    assert s.labelled == 4 and s.exit_code == 0 and not s.failed
    for i in range(4):
        assert np.array_equal(st.labels("y8p4", i), want[i])


def test_a_layout_the_shard_reader_does_not_handle_goes_through_zarr(tmp_path, monkeypatch):
    from acbins.pipeline import label as L
    from acbins.store import label_writer as W

    monkeypatch.setattr(L.ShardFile, "open", classmethod(lambda cls, root, name: None))
    assert W.ShardFile is L.ShardFile  # both modules take it from acbins.store.shards
    fs = make_store(tmp_path / "s.zarr", n_objects=2, specs=())
    S.create_labels(fs.path, BinSpec(8, 4), LABEL_ATTRS)
    lab = L.Labeller(str(fs.path), BinSpec(8, 4))
    assert lab.shards is None and lab.writer.shards is None and lab.source is not None
    s = run_label(fs.path, 8, 4, workers=1)
    assert s.labelled == 2 and not s.failed
    st = S.open(fs.path)
    for i in range(2):
        want = compute_labels(st.views(i).grasps7, BinSpec(8, 4))
        assert np.array_equal(st.labels("y8p4", i), want)
