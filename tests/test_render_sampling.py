import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from acbins.render.sampling import _tree_height, farthest_point_indices, sample_points


def _cloud(n, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    return (0.1 * p + [0, 0, 0.8]).astype(np.float32)


def test_unique_indices_of_requested_size():
    pts = _cloud(5000)
    idx = farthest_point_indices(pts, 1024, 0)
    assert idx.shape == (1024,) and idx.dtype == np.int64
    assert np.unique(idx).size == 1024
    assert idx.min() >= 0 and idx.max() < 5000


def test_deterministic_per_seed_and_varies_across_seeds():
    pts = _cloud(3000)
    a = farthest_point_indices(pts, 256, 7)
    b = farthest_point_indices(pts, 256, np.random.default_rng(7))
    c = farthest_point_indices(pts, 256, 8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(np.sort(a), np.sort(c))


def test_global_numpy_state_does_not_matter():
    pts = _cloud(2000)
    np.random.seed(1)  # noqa: NPY002 (fpsample's own default start uses the legacy global state)
    a = farthest_point_indices(pts, 100, 5)
    np.random.seed(2)  # noqa: NPY002
    b = farthest_point_indices(pts, 100, 5)
    np.testing.assert_array_equal(a, b)


def test_fps_covers_better_than_random():
    pts = _cloud(8000, seed=3)
    fps = pts[farthest_point_indices(pts, 512, 0)]
    rnd = pts[np.random.default_rng(0).choice(len(pts), 512, replace=False)]
    cover_fps = cKDTree(fps).query(pts)[0].max()
    cover_rnd = cKDTree(rnd).query(pts)[0].max()
    assert cover_fps < 0.7 * cover_rnd


def test_padding_when_fewer_points():
    pts = _cloud(300)
    out, n = sample_points(pts, 1024, 0)
    assert out.shape == (1024, 3) and out.dtype == np.float32 and n == 300
    np.testing.assert_array_equal(out[:300], pts)
    assert not out[300:].any()


def test_exact_and_empty():
    pts = _cloud(1024)
    out, n = sample_points(pts, 1024, 0)
    assert n == 1024 and np.array_equal(out, pts)
    out, n = sample_points(np.zeros((0, 3), np.float32), 1024, 0)
    assert n == 0 and out.shape == (1024, 3) and not out.any()


def test_duplicated_points_still_give_unique_indices():
    pts = np.repeat(_cloud(100), 20, axis=0)
    idx = farthest_point_indices(pts, 300, 0)
    assert idx.size == 300 and np.unique(idx).size == 300
    # every distinct location is in the sample before any location repeats
    assert len({tuple(p) for p in pts[idx[:100]]}) == 100


def test_rejects_bad_shapes():
    with pytest.raises(ValueError):
        farthest_point_indices(np.zeros(10), 3, 0)
    with pytest.raises(ValueError):
        farthest_point_indices(np.zeros((10, 3)), -1, 0)


@settings(max_examples=30, deadline=None)
@given(m=st.integers(1, 3000), n=st.integers(1, 1100), seed=st.integers(0, 2**31))
def test_sizes_property(m, n, seed):
    pts = _cloud(m, seed % 97)
    out, k = sample_points(pts, n, seed)
    assert k == min(m, n)
    assert out.shape == (n, 3)
    assert not out[k:].any()
    # every sampled point is one of the input points, none twice
    idx = farthest_point_indices(pts, n, seed)
    assert np.unique(idx).size == k
    np.testing.assert_array_equal(out[:k], pts[idx])
    assert 1 <= _tree_height(max(m, 2)) <= 9
