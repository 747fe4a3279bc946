"""SE(3) helpers: round trips and properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acbins import se3


def _poses(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = se3.random_rotations(rng, n)
    T[:, :3, 3] = rng.normal(size=(n, 3))
    return T


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_inverse_round_trip(seed):
    T = _poses(seed, 50)
    np.testing.assert_allclose(se3.inverse(T) @ T, np.broadcast_to(np.eye(4), T.shape), atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_quaternion_round_trip_and_sign(seed):
    T = _poses(seed, 200)
    q = se3.quat_from_matrix(T[:, :3, :3])
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(se3.matrix_from_quat(q), T[:, :3, :3], atol=1e-12)
    np.testing.assert_allclose(se3.pose_from_7(se3.pose_to_7(T)), T, atol=1e-12)


def test_quaternion_of_half_turns():
    """180-degree rotations (w = 0) are the numerically hard case of Shepperd's method."""
    for axis in np.eye(3):
        R = se3.rotation_about(axis, np.pi)
        q = se3.quat_from_matrix(R)
        np.testing.assert_allclose(np.abs(q), np.r_[0.0, np.abs(axis)], atol=1e-12)
        np.testing.assert_allclose(se3.matrix_from_quat(q), R, atol=1e-12)


def test_transform_points_matches_matrix_product():
    T = _poses(1, 3)
    p = np.random.default_rng(2).normal(size=(3, 10, 3))
    ref = (T @ np.concatenate([p, np.ones((3, 10, 1))], -1).transpose(0, 2, 1))[:, :3].transpose(
        0, 2, 1
    )
    np.testing.assert_allclose(se3.transform_points(T, p), ref, atol=1e-12)


def test_rigidity():
    T = _poses(3, 4)
    assert se3.is_rigid(T).all()
    bad = T.copy()
    bad[0, :3, :3] *= 1.1  # scaled
    bad[1, :3, 0] *= -1  # reflection, det -1
    bad[2, 0, 0] = np.nan
    bad[3, 3, 0] = 0.5
    assert not se3.is_rigid(bad).any()
    assert np.isinf(se3.rigidity_error(bad)[2])


@pytest.mark.parametrize("up", [(0, 0, 1.0)])
def test_look_at_is_opencv(up):
    rng = np.random.default_rng(0)
    eye = rng.normal(size=(100, 3))
    target = rng.normal(size=(100, 3)) * 0.1
    T = se3.look_at(eye, target, np.array(up))
    assert se3.is_rigid(T, 1e-9).all()
    z = (target - eye) / np.linalg.norm(target - eye, axis=1, keepdims=True)
    np.testing.assert_allclose(T[:, :3, 2], z, atol=1e-12)
    # the world's up projects to "up" in the image: negative camera y
    assert np.all(T[:, :3, 1] @ np.array(up) <= 1e-12)
    np.testing.assert_allclose(T[:, :3, 3], eye)


def test_look_at_poles_are_defined():
    eye = np.array([[0, 0, 1.0], [0, 0, -1.0]])
    T = se3.look_at(eye, np.zeros(3), np.array([0, 0, 1.0]))
    assert np.isfinite(T).all() and se3.is_rigid(T, 1e-9).all()


def test_quat_multiply_is_matrix_product():
    rng = np.random.default_rng(5)
    a, b = se3.random_rotations(rng, 50), se3.random_rotations(rng, 50)
    q = se3.quat_multiply(se3.quat_from_matrix(a), se3.quat_from_matrix(b))
    np.testing.assert_allclose(se3.matrix_from_quat(q), a @ b, atol=1e-12)


def test_relative_poses_7_equal_the_matrix_route():
    rng = np.random.default_rng(6)
    A = np.tile(np.eye(4), (20, 1, 1))
    B = np.tile(np.eye(4), (30, 1, 1))
    A[:, :3, :3], A[:, :3, 3] = se3.random_rotations(rng, 20), rng.normal(size=(20, 3))
    B[:, :3, :3], B[:, :3, 3] = se3.random_rotations(rng, 30), rng.normal(size=(30, 3))
    B[0, :3, :3] = np.diag([1.0, -1.0, -1.0])  # a half-turn (w = 0)
    A[0] = np.eye(4)
    got = se3.relative_poses_7(A, B)
    want = se3.inverse(A)[:, None] @ B[None]
    assert got.shape == (20, 30, 7)
    assert (got[..., 3] >= 0).all()
    np.testing.assert_allclose(se3.pose_from_7(got), want, atol=1e-12)
    # the quaternions themselves equal the matrix route's (same sign rule) away from w = 0
    ref = se3.pose_to_7(want)
    away = ref[..., 3] > 1e-6
    np.testing.assert_allclose(got[away], ref[away], atol=1e-12)
