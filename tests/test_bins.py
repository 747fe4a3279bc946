"""Tests of acbins.bins: GoNet's pitch/yaw bins."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from acbins.bins import GROUND_TRUTH, PAPER_SPECS, BinSpec, second_principal_axis
from acbins.conventions import GROUND_TRUTH_RESOLUTION, PAPER_RESOLUTIONS, YAW_CONVENTION
from acbins.se3 import approach, matrix_from_quat, random_rotations, rotation_about

SETTINGS = settings(max_examples=60, deadline=None)
specs = st.builds(BinSpec, st.integers(1, 255), st.integers(1, 255))
paper_specs = st.sampled_from([*PAPER_SPECS, GROUND_TRUTH])
finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
vectors = arrays(np.float64, 3, elements=finite).filter(lambda v: np.abs(v).max() > 0)
quats = arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 1e-3)


def reference_label(a: tuple[float, float, float], ny: int, np_: int) -> tuple[int, int]:
    """Scalar, loop-free-of-numpy reading of DESIGN.md's formulas, for comparison."""
    x, y, z = (float(v) for v in a)
    beta = math.acos(max(-1.0, min(1.0, z / math.hypot(x, y, z))))
    gamma = math.atan2(y + 0.0, x + 0.0) % (2 * math.pi)
    if gamma >= 2 * math.pi:
        gamma = math.nextafter(2 * math.pi, 0.0)
    c_pitch = min(math.floor(np_ * beta / math.pi), np_ - 1)
    c_yaw = min(math.floor(ny * gamma / (2 * math.pi)), ny - 1)
    return c_pitch, c_yaw


# --- construction and names -------------------------------------------------------------------
def test_name_parse_and_counts():
    b = BinSpec(8, 4)
    assert b.name == "y8p4" == str(b)
    assert b.n_bins == 32
    assert BinSpec.parse("y8p4") == b
    assert BinSpec.parse("y16p8") == GROUND_TRUTH
    assert (GROUND_TRUTH.ny, GROUND_TRUTH.np) == GROUND_TRUTH_RESOLUTION
    assert [(s.ny, s.np) for s in PAPER_SPECS] == list(PAPER_RESOLUTIONS)
    assert BinSpec(np.int64(4), np.int32(2)) == BinSpec(4, 2)
    assert type(BinSpec(np.int64(4), 2).ny) is int
    assert hash(BinSpec(4, 2)) == hash(BinSpec.parse("y4p2"))


@pytest.mark.parametrize(
    "ny, np_", [(0, 1), (1, 0), (256, 1), (1, 256), (-3, 2), (True, 2), (4.0, 2), ("8", 4)]
)
def test_invalid_spec_raises(ny, np_):
    with pytest.raises(ValueError, match=r"(yaw|pitch) bins \(--n[yp]\)"):
        BinSpec(ny, np_)


@pytest.mark.parametrize("name", ["y8", "p4y8", "y8p", "Y8P4", "y-8p4", "y8p4x", "", "y0p4"])
def test_parse_rejects_bad_names(name):
    with pytest.raises(ValueError):
        BinSpec.parse(name)


def test_frozen():
    b = BinSpec(8, 4)
    with pytest.raises(AttributeError):
        b.ny = 3  # type: ignore[misc]


@given(specs)
@SETTINGS
def test_parse_round_trip(b):
    assert BinSpec.parse(b.name) == b


# --- angles and labels ------------------------------------------------------------------------
def test_angles_known_values():
    b = BinSpec(8, 4)
    pitch, yaw = b.angles([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, 2], [0, 0, -3]])
    np.testing.assert_allclose(pitch, [np.pi / 2] * 4 + [0, np.pi])
    np.testing.assert_allclose(yaw, [0, np.pi / 2, np.pi, 3 * np.pi / 2, 0, 0])
    # one vector gives scalars; non-unit vectors are normalised
    p, y = b.angles([0, 0.5, 0.5])
    assert np.ndim(p) == 0 and np.ndim(y) == 0
    assert p == pytest.approx(np.pi / 4) and y == pytest.approx(np.pi / 2)


@pytest.mark.parametrize("spec", [*PAPER_SPECS, GROUND_TRUTH, BinSpec(3, 5), BinSpec(255, 255)])
def test_centre_direction_labels_back(spec):
    flat = np.arange(spec.n_bins)
    d = spec.centre_direction(flat)
    assert d.shape == (spec.n_bins, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0)
    np.testing.assert_array_equal(spec.flat_of(d), flat)
    np.testing.assert_array_equal(spec.label(d), spec.unflat(flat))


def test_centre_angles_inside_intervals():
    b = BinSpec(16, 8)
    flat = np.arange(b.n_bins)
    pitch, yaw = b.centre_angles(flat)
    iv = b.intervals(flat)
    assert iv.shape == (b.n_bins, 2, 2)
    assert ((iv[:, 0, 0] < pitch) & (pitch < iv[:, 0, 1])).all()
    assert ((iv[:, 1, 0] < yaw) & (yaw < iv[:, 1, 1])).all()
    np.testing.assert_allclose(iv[:, 0, 1] - iv[:, 0, 0], np.pi / 8)
    np.testing.assert_allclose(iv[:, 1, 1] - iv[:, 1, 0], 2 * np.pi / 16)
    np.testing.assert_allclose(
        b.pitch_interval(np.array([0, 7])), [[0, np.pi / 8], [7 * np.pi / 8, np.pi]]
    )
    np.testing.assert_allclose(b.yaw_interval(15), [15 * np.pi / 8, 2 * np.pi])


@given(paper_specs, quats, st.floats(-10, 10, allow_nan=False))
@SETTINGS
def test_label_invariant_to_roll(spec, q, angle):
    T = np.eye(4)
    T[:3, :3] = matrix_from_quat(q)
    T[:3, 3] = [0.1, -0.2, 0.5]
    rolled = T.copy()
    # roll about the grasp's own z (approach) axis, i.e. a right multiplication
    rolled[:3, :3] = T[:3, :3] @ rotation_about(np.array([0.0, 0.0, 1.0]), angle)
    np.testing.assert_array_equal(spec.label_poses(rolled), spec.label_poses(T))
    # the same roll as a left multiplication about the camera-frame approach vector
    left = rotation_about(approach(T), angle) @ T[:3, :3]
    np.testing.assert_allclose(left, rolled[:3, :3], atol=1e-12)


def test_label_invariant_to_roll_vectorised():
    rng = np.random.default_rng(0)
    n = 2000
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = random_rotations(rng, n)
    rolled = T.copy()
    rolled[:, :3, :3] = T[:, :3, :3] @ rotation_about(
        np.broadcast_to([0.0, 0.0, 1.0], (n, 3)), rng.uniform(-np.pi, np.pi, n)
    )
    for spec in PAPER_SPECS:
        np.testing.assert_array_equal(spec.label_poses(rolled), spec.label_poses(T))


@pytest.mark.parametrize("spec", [*PAPER_SPECS, GROUND_TRUTH, BinSpec(7, 3)])
@pytest.mark.parametrize("xy", [(0.0, 0.0), (-0.0, -0.0), (1e-300, -1e-300), (-1e-9, 3e-9)])
def test_poles(spec, xy):
    x, y = xy
    top = spec.label([x, y, 1.0])
    bottom = spec.label([x, y, -2.0])
    assert top[0] == 0
    assert bottom[0] == spec.np - 1
    assert spec.angles([x, y, 1.0])[0] == pytest.approx(0.0, abs=1e-8)
    assert spec.angles([x, y, -1.0])[0] == pytest.approx(np.pi, abs=1e-8)
    assert 0 <= top[1] < spec.ny and 0 <= bottom[1] < spec.ny


def test_pole_yaw_is_documented_zero():
    b = BinSpec(8, 4)
    for x, y in [(0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0)]:
        assert b.angles([x, y, 1.0])[1] == 0.0
        assert b.label([x, y, -1.0]).tolist() == [3, 0]


@pytest.mark.parametrize("spec", [*PAPER_SPECS, GROUND_TRUTH, BinSpec(255, 1), BinSpec(1, 1)])
def test_yaw_seam(spec):
    last = spec.ny - 1
    below = [[1.0, -1e-20, 0.0], [1.0, -1e-300, 0.3], [1.0, -1e-12, 0.0], [1.0, -5e-324, 0.0]]
    _, yaw = spec.angles(below)
    assert (yaw < 2 * np.pi).all() and (yaw > 2 * np.pi - 1e-11).all()
    np.testing.assert_array_equal(spec.label(below)[:, 1], last)
    # exactly zero yaw (and a signed zero) -> bin 0; a signed zero on the -x side -> yaw pi
    np.testing.assert_array_equal(spec.label([[1.0, 0.0, 0.0], [1.0, -0.0, 0.0]])[:, 1], 0)
    assert spec.angles([-1.0, -0.0, 0.0])[1] == pytest.approx(np.pi)
    assert spec.label([-1.0, -0.0, 0.0])[1] == spec.label([-1.0, 0.0, 0.0])[1]
    assert spec.label([1.0, 1e-300, 0.0])[1] == 0


@given(specs, arrays(np.float64, (5, 3), elements=finite))
@SETTINGS
def test_angles_and_labels_in_range(spec, a):
    a = a[np.abs(a).max(axis=-1) > 0]
    pitch, yaw = spec.angles(a)
    assert ((pitch >= 0) & (pitch <= np.pi)).all()
    assert ((yaw >= 0) & (yaw < 2 * np.pi)).all()
    lab = spec.label(a)
    assert lab.dtype == np.uint8 and lab.shape == (*a.shape[:-1], 2)
    assert (lab[..., 0] < spec.np).all() and (lab[..., 1] < spec.ny).all()


def _near_edge(a, spec: BinSpec, eps: float = 1e-9) -> bool:
    """Is ``a`` within float rounding of a bin edge? There, two correct roundings of the same
    formula may land on either side (e.g. pitch pi/4 with 44 pitch bins: exactly edge 11)."""
    x, y, z = (float(v) for v in a)
    r = math.hypot(x, y, z)
    p = spec.np * math.acos(max(-1.0, min(1.0, z / r))) / math.pi
    q = spec.ny * (math.atan2(y + 0.0, x + 0.0) % (2 * math.pi)) / (2 * math.pi)
    return any(0 < abs(v - round(v)) < eps * max(1.0, abs(v)) or v == round(v) for v in (p, q))


@given(specs, vectors)
@SETTINGS
def test_matches_scalar_reference_hypothesis(spec, a):
    got = tuple(spec.label(a).tolist())
    want = reference_label(a, spec.ny, spec.np)
    if _near_edge(a, spec):
        assert all(abs(g - w) <= 1 for g, w in zip(got, want, strict=True)), (got, want)
    else:
        assert got == want


def test_matches_scalar_reference_random():
    rng = np.random.default_rng(1)
    a = rng.standard_normal((3000, 3)) * rng.choice([1e-6, 1.0, 1e6], size=(3000, 1))
    a[:100, :2] *= 1e-9  # near the poles
    a[100:200, 1] *= 1e-12  # near the seam, both sides
    for spec in [*PAPER_SPECS, BinSpec(5, 3), BinSpec(255, 255)]:
        got = spec.label(a)
        want = np.array([reference_label(v, spec.ny, spec.np) for v in a])
        np.testing.assert_array_equal(got, want)


def test_vectorised_over_leading_shape_and_float32():
    rng = np.random.default_rng(2)
    a = rng.standard_normal((2, 3, 4, 3))
    b = BinSpec(8, 4)
    lab = b.label(a)
    assert lab.shape == (2, 3, 4, 2)
    np.testing.assert_array_equal(lab.reshape(-1, 2), b.label(a.reshape(-1, 3)))
    np.testing.assert_array_equal(
        b.label(a.astype(np.float32)), b.label(a.astype(np.float32).astype(np.float64))
    )
    T = np.tile(np.eye(4), (2, 5, 1, 1))
    T[..., :3, :3] = random_rotations(rng, 10).reshape(2, 5, 3, 3)
    np.testing.assert_array_equal(b.label_poses(T), b.label(T[..., :3, 2]))
    assert b.flat_of(a).shape == (2, 3, 4)


@pytest.mark.parametrize(
    "bad", [[0.0, 0.0, 0.0], [np.nan, 0.0, 1.0], [np.inf, 0.0, 0.0], [[1.0, 0.0, 0.0], [0, 0, 0]]]
)
def test_bad_vectors_raise(bad):
    with pytest.raises(ValueError):
        BinSpec(8, 4).label(bad)


def test_bad_shapes_raise():
    b = BinSpec(8, 4)
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        b.label([1.0, 0.0])
    with pytest.raises(ValueError, match=r"\(\.\.\., 4, 4\)"):
        b.label_poses(np.eye(3))
    with pytest.raises(ValueError):
        b.label_angles(4.0, 0.0)
    with pytest.raises(ValueError):
        b.label_angles(1.0, 2 * np.pi)


def test_tiny_vectors_do_not_underflow():
    b = BinSpec(16, 8)
    np.testing.assert_array_equal(b.label([[1e-200, 1e-200, 1e-200]]), b.label([[1.0, 1.0, 1.0]]))
    np.testing.assert_array_equal(b.label([[1e300, -1e300, 1e300]]), b.label([[1.0, -1.0, 1.0]]))


# --- flat indices -------------------------------------------------------------------------------
@given(specs)
@SETTINGS
def test_flat_unflat_round_trip(spec):
    flat = np.arange(spec.n_bins)
    lab = spec.unflat(flat)
    assert lab.dtype == np.uint8
    np.testing.assert_array_equal(spec.flat(lab), flat)
    np.testing.assert_array_equal(lab[:, 0].astype(int) * spec.ny + lab[:, 1], flat)
    assert spec.flat(lab).dtype == np.int64


def test_flat_rejects_out_of_range():
    b = BinSpec(8, 4)
    with pytest.raises(ValueError):
        b.flat(np.array([4, 0], dtype=np.uint8))
    with pytest.raises(ValueError):
        b.flat(np.array([0, 8]))
    with pytest.raises(ValueError):
        b.unflat(32)
    with pytest.raises(ValueError):
        b.unflat(-1)
    with pytest.raises(ValueError):
        b.unflat(1.0)
    with pytest.raises(ValueError):
        b.pitch_interval(4)
    with pytest.raises(ValueError):
        b.yaw_interval(8)


def test_in_bin():
    b = BinSpec(8, 4)
    d = b.centre_direction(np.arange(32))
    assert b.in_bin(d, np.arange(32)).all()
    assert not b.in_bin(d, (np.arange(32) + 1) % 32).any()


# --- overlaps -------------------------------------------------------------------------------
def test_coarse_bins_overlap_four_ground_truth_bins():
    coarse = BinSpec(8, 4)
    M = coarse.overlap_matrix(GROUND_TRUTH)
    assert M.shape == (32, 128) and M.dtype == bool
    assert (M.sum(axis=1) == 4).all()
    assert (M.sum(axis=0) == 1).all()  # the fine bins partition each coarse bin
    # the fine bins overlapping a coarse bin are exactly those whose centre lies in it
    owner = coarse.flat_of(GROUND_TRUTH.centre_direction(np.arange(128)))
    for c in range(32):
        np.testing.assert_array_equal(
            coarse.overlapping(c, GROUND_TRUTH), np.flatnonzero(owner == c)
        )
    # coarse bin 0 is pitch [0, pi/4), yaw [0, pi/4): fine pitch 0-1, yaw 0-1
    assert coarse.overlapping(0, GROUND_TRUTH).tolist() == [0, 1, 16, 17]


@pytest.mark.parametrize("spec", PAPER_SPECS)
def test_paper_specs_vs_ground_truth(spec):
    M = spec.overlap_matrix(GROUND_TRUTH)
    expected = (GROUND_TRUTH.ny // spec.ny) * (GROUND_TRUTH.np // spec.np)
    assert (M.sum(axis=1) == expected).all()
    assert (M.sum(axis=0) == 1).all()


def test_overlap_with_itself_is_identity():
    for spec in [*PAPER_SPECS, BinSpec(5, 3)]:
        np.testing.assert_array_equal(spec.overlap_matrix(spec), np.eye(spec.n_bins, dtype=bool))


small_specs = st.builds(BinSpec, st.integers(1, 17), st.integers(1, 9))


@given(small_specs, small_specs)
@SETTINGS
def test_overlap_matches_float_interval_check(a, b):
    ia = a.intervals(np.arange(a.n_bins))
    ib = b.intervals(np.arange(b.n_bins))
    lo = np.maximum(ia[:, None, :, 0], ib[None, :, :, 0])
    hi = np.minimum(ia[:, None, :, 1], ib[None, :, :, 1])
    # positive overlap on both axes, with a margin well above float error and below any width
    want = ((hi - lo) > 1e-9).all(axis=-1)
    np.testing.assert_array_equal(a.overlap_matrix(b), want)
    np.testing.assert_array_equal(b.overlap_matrix(a), want.T)


def test_overlapping_rejects_bad_input():
    with pytest.raises(TypeError):
        BinSpec(8, 4).overlap_matrix((16, 8))  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        BinSpec(8, 4).overlapping(np.array([0, 1]), GROUND_TRUTH)


# --- bin selection --------------------------------------------------------------------------
@pytest.mark.parametrize("spec", [*PAPER_SPECS, GROUND_TRUTH, BinSpec(3, 3)])
def test_topdown_horizontal_camera(spec):
    # camera looking horizontally: OpenCV y points down, so gravity is +y
    flat = spec.topdown_bin([0.0, 9.81, 0.0])
    iv = spec.intervals(flat)
    assert iv[0, 0] <= np.pi / 2 <= iv[0, 1]
    assert iv[1, 0] <= np.pi / 2 <= iv[1, 1]
    assert flat == spec.flat_of(np.array([0.0, 1.0, 0.0]))


def test_topdown_known_bins_and_vectorised():
    b = BinSpec(8, 4)
    # pitch pi/2 and yaw pi/2 sit on edges; the half-open intervals put them in bin 2 each
    assert int(b.topdown_bin([0, 1, 0])) == 2 * 8 + 2
    # camera looking straight down: gravity along +z -> the pole bin
    assert int(b.topdown_bin([0, 0, 1])) == 0
    g = np.array([[0, 1, 0], [0, 0, 1], [0, -1, 0]], dtype=float)
    np.testing.assert_array_equal(b.topdown_bin(g), [18, 0, 2 * 8 + 6])
    with pytest.raises(ValueError):
        b.topdown_bin([0, 0, 0])


def _elongated_cloud(R: np.ndarray, sigmas=(0.1, 0.03, 0.005), n=4000, seed=3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    local = rng.standard_normal((n, 3)) * np.asarray(sigmas)
    return local @ R.T + np.array([0.05, -0.02, 0.8])  # in front of the camera


def test_pca_known_axes():
    b = BinSpec(8, 4)
    pts = _elongated_cloud(np.eye(3)[:, [0, 1, 2]])  # longest x, then y, then z
    bins, v2 = b.pca_bins(pts)
    np.testing.assert_allclose(v2, [0.0, 1.0, 0.0], atol=0.02)
    assert bins.shape == (2,) and bins.dtype == np.int64
    assert bins.tolist() == [int(b.flat_of(v2)), int(b.flat_of(-v2))]
    # +y: pitch ~pi/2, yaw ~pi/2;  -y: pitch ~pi/2, yaw ~3pi/2
    iv = b.intervals(bins)
    assert iv[0, 1, 0] <= np.pi / 2 + 0.05 and iv[0, 1, 1] >= np.pi / 2 - 0.05
    assert iv[1, 1, 0] <= 3 * np.pi / 2 + 0.05 and iv[1, 1, 1] >= 3 * np.pi / 2 - 0.05


@given(quats)
@settings(max_examples=25, deadline=None)
def test_pca_rotated_cloud(q):
    R = matrix_from_quat(q)
    pts = _elongated_cloud(R, n=2000)
    v2 = second_principal_axis(pts)
    assert abs(abs(v2 @ R[:, 1]) - 1.0) < 1e-3
    k = np.argmax(np.abs(v2))
    assert v2[k] > 0  # the documented sign rule
    # the rule does not depend on point order or on the sign eigh happens to return
    np.testing.assert_allclose(second_principal_axis(pts[::-1]), v2, atol=1e-9)
    bins, v = BinSpec(16, 8).pca_bins(pts)
    np.testing.assert_array_equal(bins, BinSpec(16, 8).flat_of(np.stack([v, -v])))


def test_pca_rejects_bad_clouds():
    with pytest.raises(ValueError):
        second_principal_axis(np.zeros((2, 3)))
    with pytest.raises(ValueError):
        second_principal_axis(np.zeros((10, 2)))
    with pytest.raises(ValueError):
        second_principal_axis(np.full((10, 3), np.nan))


# --- record ---------------------------------------------------------------------------------
def test_as_dict_round_trip():
    b = BinSpec(16, 8)
    d = b.as_dict()
    assert json.loads(json.dumps(d)) == d
    assert d["ny"] == 16 and d["np"] == 8 and d["name"] == "y16p8"
    assert d["yaw_convention"] == YAW_CONVENTION == "atan2_mod_2pi"
    assert d["bin_index"] == "c_pitch * ny + c_yaw"
    assert BinSpec.from_dict(d) == b
    with pytest.raises(ValueError, match="yaw_convention"):
        BinSpec.from_dict({**d, "yaw_convention": "atan2_plus_pi"})
