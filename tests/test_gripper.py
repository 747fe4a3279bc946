"""The Panda gripper model: control points, collision boxes, closing region."""

from __future__ import annotations

import fcl
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acbins import gripper, se3
from acbins.conventions import CONTROL_POINTS, FINGERTIP_OFFSET, MAX_OPENING


def _poses(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = se3.random_rotations(rng, n)
    T[:, :3, 3] = rng.normal(scale=0.2, size=(n, 3))
    return T


def test_control_points_of_identity_are_the_conventions():
    np.testing.assert_array_equal(gripper.control_points(np.eye(4)), CONTROL_POINTS)


def test_control_points_follow_the_pose_and_keep_leading_axes():
    T = _poses(1, 12).reshape(3, 4, 4, 4)
    cp = gripper.control_points(T)
    assert cp.shape == (3, 4, 6, 3)
    expected = CONTROL_POINTS @ T[1, 2, :3, :3].T + T[1, 2, :3, 3]
    np.testing.assert_allclose(cp[1, 2], expected, atol=1e-12)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_symmetric_control_points_are_those_of_the_rolled_pose(seed):
    T = _poses(seed, 30)
    rolled = gripper.symmetric_poses(T)
    # rolling about the approach axis keeps the approach and flips the closing direction
    np.testing.assert_allclose(rolled[:, :3, 2], T[:, :3, 2], atol=1e-15)
    np.testing.assert_allclose(rolled[:, :3, 0], -T[:, :3, 0], atol=1e-15)
    assert se3.is_rigid(rolled).all()
    np.testing.assert_allclose(
        gripper.symmetric_control_points(T), gripper.control_points(rolled), atol=1e-12
    )
    # and it is a different set of points per index: the fingers really swapped
    assert not np.allclose(gripper.symmetric_control_points(T), gripper.control_points(T))


def test_boxes_match_the_published_geometry():
    hand, left, right = gripper.gripper_boxes()
    assert hand.name == "hand" and left.name == "finger_neg_x" and right.name == "finger_pos_x"
    np.testing.assert_allclose(hand.extents, (0.204, 0.0632, 0.066))
    np.testing.assert_allclose(hand.lower[2], 0.0)
    # the pads face each other MAX_OPENING apart, the fingers start on the palm and end at
    # Acronym's fingertip height, above the fingertip centre of the conventions
    np.testing.assert_allclose(left.upper[0], -MAX_OPENING / 2)
    np.testing.assert_allclose(right.lower[0], MAX_OPENING / 2)
    for f in (left, right):
        np.testing.assert_allclose(f.lower[2], hand.upper[2])
        np.testing.assert_allclose(f.upper[2], 0.11217)
        assert f.lower[2] < FINGERTIP_OFFSET < f.upper[2]
    # the 6-DOF GraspNet finger control points lie inside the finger boxes (same gripper)
    for i, f in ((2, right), (3, left), (4, right), (5, left)):
        p = CONTROL_POINTS[i]
        assert np.all(p >= f.lower) and np.all(p <= f.upper), i


def test_boxes_follow_the_opening_and_reject_impossible_ones():
    _, left, right = gripper.gripper_boxes(0.03)
    np.testing.assert_allclose(right.lower[0] - left.upper[0], 0.03)
    for bad in (0.0, -0.01, MAX_OPENING + 1e-3, float("nan")):
        with pytest.raises(ValueError, match="opening"):
            gripper.gripper_boxes(bad)


def test_trimesh_model_is_the_same_boxes():
    mesh = gripper.gripper_mesh()
    boxes = gripper.gripper_boxes()
    np.testing.assert_allclose(mesh.bounds[0], [-0.102, -0.0316, 0.0], atol=1e-12)
    np.testing.assert_allclose(mesh.bounds[1], [0.102, 0.0316, 0.11217], atol=1e-12)
    # the boxes do not overlap, so the volumes add up
    np.testing.assert_allclose(mesh.volume, sum(np.prod(b.extents) for b in boxes), rtol=1e-9)
    T = _poses(3, 1)[0]
    moved = gripper.gripper_mesh(pose=T)
    np.testing.assert_allclose(moved.vertices, se3.transform_points(T, mesh.vertices), atol=1e-12)


def _touches(objs, centre, radius=0.003) -> bool:
    ball = fcl.CollisionObject(fcl.Sphere(radius), fcl.Transform(np.asarray(centre, float)))
    return any(fcl.collide(o, ball, fcl.CollisionRequest()) for o in objs)


def test_fcl_model_is_solid_where_the_boxes_are():
    objs = gripper.fcl_gripper()
    assert len(objs) == 3
    assert _touches(objs, [0.0, 0.0, 0.03])  # palm
    assert _touches(objs, [0.05, 0.0, 0.09])  # +x finger
    assert _touches(objs, [-0.05, 0.0, 0.09])  # -x finger
    assert not _touches(objs, [0.0, 0.0, FINGERTIP_OFFSET])  # between the pads
    assert not _touches(objs, [0.0, 0.0, 0.125])  # beyond the fingertips
    assert not _touches(objs, [0.0, 0.05, 0.03])  # beside the palm


def test_closing_region_bounds_and_membership():
    lower, upper = gripper.closing_region()
    np.testing.assert_allclose(lower, [-0.04, -0.00875, 0.11217 - 0.0185])
    np.testing.assert_allclose(upper, [0.04, 0.00875, 0.11217])
    pts = np.array(
        [
            [0.0, 0.0, FINGERTIP_OFFSET],  # the fingertip centre
            [0.0399, 0.008, 0.112],  # a corner, just inside
            [0.041, 0.0, FINGERTIP_OFFSET],  # past a pad
            [0.0, 0.01, FINGERTIP_OFFSET],  # beside the pads
            [0.0, 0.0, 0.08],  # below the pads (between the finger roots)
        ]
    )
    np.testing.assert_array_equal(gripper.in_closing_region(pts), [True, True, False, False, False])
    assert gripper.in_closing_region(pts.reshape(5, 1, 3)).shape == (5, 1)
    assert not gripper.in_closing_region([0.03, 0.0, FINGERTIP_OFFSET], opening=0.05)


def test_pad_samples_cover_the_pad_centre_first():
    yz = gripper.pad_samples(5, 5)
    assert yz.shape == (25, 2)
    lower, upper = gripper.closing_region()
    assert np.all(yz >= lower[1:]) and np.all(yz <= upper[1:])
    np.testing.assert_allclose(yz[0], [0.0, 0.11217 - 0.0185 / 2])
    # symmetric under y -> -y, which the roll symmetry of the oracle relies on
    mirrored = yz * [-1.0, 1.0]
    assert {tuple(np.round(p, 12)) for p in mirrored} == {tuple(np.round(p, 12)) for p in yz}
    with pytest.raises(ValueError):
        gripper.pad_samples(0, 3)
