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
