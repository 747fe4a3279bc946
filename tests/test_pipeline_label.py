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
from acbins.pipeline.label import LabelError, compute_labels, run_label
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
    assert spec.attrs["bins"] == BinSpec(8, 4).as_dict()
    assert spec.attrs["conventions"] == conventions.record()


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
