"""Antipodal, perturbed and random grasp candidates: geometry, mix, determinism."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from acbins.conventions import FINGERTIP_OFFSET, MAX_OPENING
from acbins.grasps import antipodal as ap
from acbins.se3 import is_rigid


@pytest.fixture
def slab() -> trimesh.Trimesh:
    """4 cm thick in x, 20 cm in y and z: only the x faces make graspable pairs."""
    return trimesh.creation.box(extents=[0.04, 0.2, 0.2])


def _fingertip_centre(T: np.ndarray) -> np.ndarray:
    return T[:, :3, 3] + FINGERTIP_OFFSET * T[:, :3, 2]


def test_sample_surface_lies_on_the_surface(slab):
    p, n = ap.sample_surface(slab, 500, np.random.default_rng(0))
    assert p.shape == n.shape == (500, 3)
    _, dist, _ = trimesh.proximity.closest_point(slab, p)
    assert dist.max() < 1e-9
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    # area-weighted: the two 20x20 cm faces hold 0.08 of the 0.112 m^2
    on_x = np.isclose(np.abs(p[:, 0]), 0.02)
    assert 0.65 < on_x.mean() < 0.78


def test_antipodal_grasps_span_the_slab(slab):
    T, contacts = ap.antipodal_grasps(slab, 300, np.random.default_rng(1), cone=0.2)
    assert T.shape == (300, 4, 4) and contacts.shape == (300, 2, 3)
    assert is_rigid(T).all()
    width = np.linalg.norm(contacts[:, 1] - contacts[:, 0], axis=1)
    assert (width < MAX_OPENING).all()
    # only the 4 cm direction can be spanned (corner cuts are no pairs): closing axis ~ +-x,
    # contacts on opposite big faces, width 4 cm / cos(cone) at most
    assert (np.abs(T[:, 0, 0]) > np.cos(0.2) - 1e-9).all()
    np.testing.assert_allclose(np.abs(contacts[..., 0]), 0.02, atol=1e-7)
    assert (width >= 0.04 - 1e-7).all() and (width <= 0.04 / np.cos(0.2) + 1e-7).all()
    np.testing.assert_allclose(np.einsum("ni,ni->n", T[:, :3, 0], T[:, :3, 2]), 0.0, atol=1e-12)
    # roll is uniform: approach directions cover both signs of y and z
    assert (T[:, 1, 2] > 0.5).any() and (T[:, 1, 2] < -0.5).any()
    assert (T[:, 2, 2] > 0.5).any() and (T[:, 2, 2] < -0.5).any()


def test_contact_midpoint_lies_between_the_pads_at_the_drawn_depth(slab):
    depth = (0.01, 0.02)
    T, contacts = ap.antipodal_grasps(slab, 200, np.random.default_rng(2), depth=depth)
    offset = contacts.mean(axis=1) - T[:, :3, 3]
    along = np.einsum("ni,ni->n", offset, T[:, :3, 2])
    # on the approach axis (between the fingers), U(depth) behind the fingertip centre
    np.testing.assert_allclose(offset - along[:, None] * T[:, :3, 2], 0.0, atol=1e-12)
    behind = FINGERTIP_OFFSET - along
    assert (behind >= depth[0] - 1e-12).all() and (behind <= depth[1] + 1e-12).all()
    assert behind.std() > 0.002
    # and the closing axis is along the pair
    pair = contacts[:, 1] - contacts[:, 0]
    pair /= np.linalg.norm(pair, axis=1, keepdims=True)
    np.testing.assert_allclose(np.abs(np.einsum("ni,ni->n", pair, T[:, :3, 0])), 1.0, atol=1e-9)


def test_no_pairs_on_an_object_wider_than_the_gripper():
    big = trimesh.creation.box(extents=[0.12, 0.12, 0.12])
    T, contacts = ap.antipodal_grasps(big, 50, np.random.default_rng(0), max_rounds=2)
    assert T.shape == (0, 4, 4) and contacts.shape == (0, 2, 3)
    c = ap.sample_candidates(big, 100, np.random.default_rng(0))
    assert len(c) == 100 and (c.source == ap.RANDOM).all()
    assert is_rigid(c.poses).all()


def test_sample_candidates_follow_the_mix_and_the_seed(slab):
    mix = ap.CandidateMix(antipodal=0.5, perturbed=0.3, random=0.2)
    a = ap.sample_candidates(slab, 1000, np.random.default_rng(42), mix)
    b = ap.sample_candidates(slab, 1000, np.random.default_rng(42), mix)
    c = ap.sample_candidates(slab, 1000, np.random.default_rng(43), mix)
    np.testing.assert_array_equal(np.bincount(a.source, minlength=3), [500, 300, 200])
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.source, b.source)
    assert not np.array_equal(a.poses, c.poses)
    assert is_rigid(a.poses).all()
    assert a.poses.dtype == np.float64


def test_perturbations_are_near_misses(slab):
    rng = np.random.default_rng(3)
    T, _ = ap.antipodal_grasps(slab, 1, rng)
    P = ap.perturb_grasps(T, 4000, rng, translation=0.01, rotation=0.3)
    assert P.shape == (4000, 4, 4) and is_rigid(P).all()
    # rotation about the fingertip centre by |N(0, 0.3)|: mean angle 0.3 * sqrt(2 / pi)
    R_rel = P[:, :3, :3] @ T[0, :3, :3].T
    angle = np.arccos(np.clip((np.trace(R_rel, axis1=1, axis2=2) - 1) / 2, -1, 1))
    assert abs(angle.mean() - 0.3 * np.sqrt(2 / np.pi)) < 0.02
    # then the fingertip centre moves by N(0, 0.01^2 I): mean norm 0.01 * 2 sqrt(2 / pi)
    shift = _fingertip_centre(P) - _fingertip_centre(T)
    assert abs(np.linalg.norm(shift, axis=1).mean() - 0.02 * np.sqrt(2 / np.pi)) < 0.001
    np.testing.assert_allclose(shift.mean(axis=0), 0.0, atol=0.001)


def test_perturb_refuses_an_empty_set():
    with pytest.raises(ValueError, match="empty"):
        ap.perturb_grasps(np.zeros((0, 4, 4)), 5, np.random.default_rng(0))


def test_random_grasps_are_near_the_surface(slab):
    T = ap.random_grasps(slab, 1000, np.random.default_rng(4), standoff=0.02, depth=(0.0, 0.04))
    assert is_rigid(T).all()
    _, dist, _ = trimesh.proximity.closest_point(slab, _fingertip_centre(T))
    assert dist.max() < 0.02 + 0.04 + 1e-9
    assert np.median(dist) < 0.03
    # orientations uniform: approach z has mean ~0
    assert np.abs(T[:, :3, 2].mean(axis=0)).max() < 0.1


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 5000), st.floats(0, 1), st.floats(0, 1), st.floats(0.01, 1))
def test_mix_counts_sum_to_n(n, a, p, r):
    counts = ap.CandidateMix(a, p, r).counts(n)
    assert sum(counts) == n and min(counts) >= 0
    exact = n * np.array([a, p, r]) / (a + p + r)
    assert np.abs(np.array(counts) - exact).max() < 1.0 + 1e-9


def test_mix_rejects_bad_fractions():
    with pytest.raises(ValueError, match="mix"):
        ap.CandidateMix(0, 0, 0).counts(10)
    with pytest.raises(ValueError, match="mix"):
        ap.CandidateMix(-1, 1, 1).counts(10)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_grasp_from_contacts_frames(seed):
    rng = np.random.default_rng(seed)
    k = 64
    closing = rng.standard_normal((k, 3))
    mid = rng.normal(0, 0.1, (k, 3))
    roll = rng.uniform(0, 2 * np.pi, k)
    depth = rng.uniform(0.05, 0.1, k)
    T = ap.grasp_from_contacts(mid, closing, roll, depth)
    assert is_rigid(T, atol=1e-9).all()
    x = closing / np.linalg.norm(closing, axis=1, keepdims=True)
    np.testing.assert_allclose(T[:, :3, 0], x, atol=1e-12)
    np.testing.assert_allclose(T[:, :3, 3] + depth[:, None] * T[:, :3, 2], mid, atol=1e-12)
    # the roll moves z around x: rolling by pi flips the approach
    T2 = ap.grasp_from_contacts(mid, closing, roll + np.pi, depth)
    np.testing.assert_allclose(T2[:, :3, 2], -T[:, :3, 2], atol=1e-12)
