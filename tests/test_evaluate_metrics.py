"""`acbins.model.grasp_metrics` on hand-made cases whose answers are known."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acbins import se3
from acbins.bins import GROUND_TRUTH, BinSpec
from acbins.model import grasp_metrics as M


def pose(t=(0.0, 0.0, 0.5), approach=(0.0, 0.0, 1.0)) -> np.ndarray:
    """A grasp pose at translation ``t`` whose +z (approach) is ``approach``."""
    z = np.asarray(approach, dtype=float)
    z /= np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = t
    return T


def tilted(base: np.ndarray, deg: float, axis=(1.0, 0.0, 0.0)) -> np.ndarray:
    """``base`` rotated by ``deg`` degrees about a grasp-frame axis perpendicular to +z."""
    T = base.copy()
    T[:3, :3] = base[:3, :3] @ se3.rotation_about(np.asarray(axis), math.radians(deg))
    return T


def stack(*poses) -> np.ndarray:
    return np.stack(poses)


TARGET = pose((0.1, -0.05, 0.6), (0.3, 0.2, 0.9))


def test_sample_exactly_on_target_covers_it():
    assert M.coverage(stack(TARGET), stack(TARGET)) == 1.0
    assert M.coverage(stack(TARGET), stack(TARGET), max_angle_deg=None) == 1.0


def test_eleven_degrees_off_does_not_cover_nine_does():
    assert M.coverage(stack(TARGET), stack(tilted(TARGET, 11.0))) == 0.0
    assert M.coverage(stack(TARGET), stack(tilted(TARGET, 9.0))) == 1.0
    # a rotation about the approach itself changes no approach direction: still covered
    assert M.coverage(stack(TARGET), stack(tilted(TARGET, 90.0, axis=(0, 0, 1)))) == 1.0


def test_two_point_one_cm_off_does_not_cover_one_point_nine_does():
    d = np.array([1.0, 2.0, -2.0]) / 3.0
    far, near = TARGET.copy(), TARGET.copy()
    far[:3, 3] += 0.021 * d
    near[:3, 3] += 0.019 * d
    assert M.coverage(stack(TARGET), stack(far)) == 0.0
    assert M.coverage(stack(TARGET), stack(near)) == 1.0
    assert M.coverage(stack(TARGET), stack(far), max_angle_deg=None) == 0.0


def test_translation_only_variant_differs_where_expected():
    # one sample 1 cm away but 30 degrees off: GraspNet's variant covers, GoNet's does not
    s = tilted(TARGET, 30.0)
    s[:3, 3] += [0.01, 0.0, 0.0]
    other = pose((0.5, 0.5, 0.5))
    targets = stack(TARGET, other)
    assert M.coverage(targets, stack(s), max_angle_deg=None) == 0.5
    assert M.coverage(targets, stack(s)) == 0.0
    assert M.covered(targets, stack(s, other)).tolist() == [False, True]


def test_coverage_without_targets_is_nan_and_match_pairs_is_ordered():
    assert math.isnan(M.coverage(np.zeros((0, 4, 4)), stack(TARGET)))
    assert M.coverage(stack(TARGET), np.zeros((0, 4, 4))) == 0.0
    ti, si = M.match_pairs(stack(TARGET, TARGET), stack(TARGET, tilted(TARGET, 5), TARGET))
    assert ti.tolist() == [0, 0, 0, 1, 1, 1] and si.tolist() == [0, 1, 2, 0, 1, 2]


def test_ratio_kept_success_and_failed_trial():
    kept = np.array([True, False, True, True])
    success = np.array([True, True, False, True])
    assert M.ratio_kept(kept) == 0.75
    assert M.success_rate(success, kept) == pytest.approx(2 / 3)
    assert M.success_rate(success) == 0.75
    nothing = np.zeros(4, dtype=bool)
    assert M.ratio_kept(nothing) == 0.0 and M.success_rate(success, nothing) == 0.0


def test_in_asked_bins_per_sample_and_as_set():
    flat = np.array([3, 5, 3, 7])
    assert M.in_asked_bins(flat, np.array([3, 3, 5, 7])).tolist() == [True, False, False, True]
    assert M.in_asked_bins(flat, np.array([3, 7])).tolist() == [True, False, True, True]


def test_coverage_targets_are_the_overlapping_ground_truth_bins():
    spec = BinSpec(4, 2)  # yaw quarter-turns, pitch halves
    # approach (1, 0.1, 0.2): pitch < pi/2, yaw ~ 0.1 rad -> bin 0 of y4p2
    t_in = pose((0, 0, 0.5), (1.0, 0.1, 0.2))
    t_out = pose((0, 0, 0.5), (-1.0, -0.1, 0.2))  # yaw ~ pi + 0.1: bin 2
    t_down = pose((0, 0, 0.5), (1.0, 0.1, -0.2))  # pitch > pi/2: pitch bin 1
    T = stack(t_in, t_out, t_down)
    assert M.coverage_targets(T, np.array([0]), spec).tolist() == [True, False, False]
    assert M.coverage_targets(T, np.array([0, 2]), spec).tolist() == [True, True, False]
    assert M.coverage_targets(T, None, None).tolist() == [True, True, True]
    # GROUND_TRUTH's bins are finer than y4p2's: exactly the nested 4 x 4 = 16 of them overlap
    assert spec.overlap_matrix(GROUND_TRUTH)[0].sum() == 16


def test_curve_and_auc_on_a_tiny_known_example():
    # three samples, best first; two targets: 0 covered by sample 0, 1 by sample 2 only
    scores = np.array([0.9, 0.8, 0.7])
    success = np.array([True, False, True])
    targets = stack(pose((0, 0, 0.5)), pose((0.2, 0, 0.5)))
    samples = stack(pose((0, 0, 0.5)), pose((0.5, 0, 0.5)), pose((0.2, 0, 0.5)))
    best = M.best_cover_score(targets, samples, scores)
    np.testing.assert_allclose(best, [0.9, 0.7])
    c = M.success_coverage_curve(scores, success, best)
    np.testing.assert_allclose(c["threshold"], [0.9, 0.8, 0.7])
    np.testing.assert_allclose(c["precision"], [1.0, 0.5, 2 / 3])
    np.testing.assert_allclose(c["coverage"], [0.5, 0.5, 1.0])
    assert c["n"].tolist() == [1, 2, 3]
    # trapezoids: (0.5 -> 0.5) adds 0, (0.5 -> 1.0) adds 0.5 * (0.5 + 2/3) / 2
    assert M.curve_auc(c["coverage"], c["precision"]) == pytest.approx(0.5 * (0.5 + 2 / 3) / 2)


def test_curve_ties_and_fixed_thresholds():
    scores = np.array([0.5, 0.5, 0.2])
    success = np.array([True, False, False])
    best = np.array([0.5, -np.inf])
    c = M.success_coverage_curve(scores, success, best)
    np.testing.assert_allclose(c["precision"], [0.5, 1 / 3])  # the tie is one point
    c = M.success_coverage_curve(scores, success, best, thresholds=np.array([0.9, 0.5, 0.0]))
    assert math.isnan(c["precision"][0]) and c["coverage"].tolist() == [0.0, 0.5, 0.5]
    assert M.curve_auc(c["coverage"], c["precision"]) == pytest.approx(0.0)
    assert math.isnan(M.curve_auc(np.array([np.nan]), np.array([1.0])))


def test_topk_success():
    scores = np.array([0.1, 0.9, 0.8, 0.3, 0.95])
    success = np.array([True, False, True, True, True])
    assert M.topk_success(scores, success, k=2) == 0.5  # 0.95 ok, 0.9 not
    assert M.topk_success(scores, success, k=3) == pytest.approx(2 / 3)
    kept = np.array([True, False, False, True, False])
    assert M.topk_success(scores, success, k=2, kept=kept) == 1.0
    assert M.topk_success(scores, success, k=2, kept=np.zeros(5, bool)) == 0.0


def test_per_bin_counts():
    side = pose(approach=(1, 0.01, 0.3))
    P = stack(side, side, pose(approach=(0, 0, -1)))
    n, s = M.per_bin_counts(P, np.array([True, False, True]))
    assert n.shape == (8, 16) and n.sum() == 3 and s.sum() == 2
    assert n[GROUND_TRUTH.label_poses(P[0])[0], GROUND_TRUTH.label_poses(P[0])[1]] == 2
    assert n[7, 0] == 1 and s[7, 0] == 1


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(0.0, 1.0), min_size=1, max_size=30),
    st.integers(0, 2**31 - 1),
)
def test_curve_matches_a_direct_count(scores, seed):
    rng = np.random.default_rng(seed)
    scores = np.round(np.asarray(scores), 2)  # ties happen
    success = rng.random(len(scores)) < 0.5
    best = np.where(rng.random(7) < 0.7, rng.choice(scores, 7), -np.inf)
    c = M.success_coverage_curve(scores, success, best)
    for t, p, cov in zip(c["threshold"], c["precision"], c["coverage"], strict=True):
        sel = scores >= t
        assert p == pytest.approx(success[sel].mean())
        assert cov == pytest.approx((best >= t).mean())
    assert 0.0 <= M.curve_auc(c["coverage"], c["precision"]) <= 1.0
