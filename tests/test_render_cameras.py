import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from acbins.conventions import DEFAULT_DISTANCE
from acbins.render.cameras import (
    aim_point,
    camera_poses_for_mesh,
    sample_camera_poses,
    view_directions,
)
from acbins.se3 import is_rigid

SPREADS = ["fibonacci", "uniform"]


def test_aim_point_is_bbox_centre_not_centroid():
    mesh = trimesh.creation.box((0.2, 0.1, 0.05))
    mesh.apply_translation([0.3, -0.1, 0.02])
    # a lopsided mesh: its centre of mass moves, its box centre does not
    cone = trimesh.creation.cone(0.05, 0.2)
    np.testing.assert_allclose(aim_point(mesh), [0.3, -0.1, 0.02], atol=1e-12)
    np.testing.assert_allclose(aim_point(cone), [0.0, 0.0, 0.1], atol=1e-12)
    assert abs(cone.center_mass[2] - 0.1) > 0.02
    np.testing.assert_allclose(aim_point(np.array([[0, 0, 0], [1, 2, 4.0]])), [0.5, 1, 2])


def test_aim_point_rejects_bad_bounds():
    with pytest.raises(ValueError):
        aim_point(np.zeros((3, 3)))
    with pytest.raises(ValueError):
        aim_point(np.array([[0, 0, 0], [np.nan, 1, 1]]))


@pytest.mark.parametrize("spread", SPREADS)
def test_poses_rigid_aimed_in_range(spread):
    target = np.array([0.1, -0.2, 0.05])
    poses = sample_camera_poses(target, 100, np.random.default_rng(3), spread=spread)
    assert poses.shape == (100, 4, 4) and poses.dtype == np.float64
    assert is_rigid(poses, atol=1e-9).all()
    eye = poses[:, :3, 3]
    dist = np.linalg.norm(eye - target, axis=1)
    lo, hi = DEFAULT_DISTANCE
    assert (dist >= lo).all() and (dist <= hi).all()
    # the optical axis (+z, OpenCV) passes through the target
    np.testing.assert_allclose(
        eye + poses[:, :3, 2] * dist[:, None], np.tile(target, (100, 1)), atol=1e-12
    )


@pytest.mark.parametrize("spread", SPREADS)
def test_up_follows_object_z(spread):
    poses = sample_camera_poses(np.zeros(3), 200, 11, spread=spread)
    x, y = poses[:, :3, 0], poses[:, :3, 1]
    # image x stays horizontal and image up (-y, OpenCV) never points down
    np.testing.assert_allclose(x[:, 2], 0.0, atol=1e-9)
    assert (-y[:, 2] >= -1e-12).all()
    assert (-y[:, 2] > 0.01).mean() > 0.95


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_fibonacci_directions_cover_all_octants(seed):
    d = view_directions(100, seed)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    octant = (d > 0) @ np.array([1, 2, 4])
    assert set(octant.tolist()) == set(range(8))
    # evenly spread: no direction far from the others' mean, sum close to zero
    assert np.linalg.norm(d.mean(axis=0)) < 0.05


def test_uniform_directions_cover_octants_and_sphere():
    d = view_directions(100, np.random.default_rng(0), spread="uniform")
    octant = (d > 0) @ np.array([1, 2, 4])
    assert set(octant.tolist()) == set(range(8))
    big = view_directions(20000, 1, spread="uniform")
    # uniform on the sphere: z is uniform on [-1, 1]
    hist = np.histogram(big[:, 2], bins=10, range=(-1, 1))[0]
    assert hist.min() > 1800 and hist.max() < 2200


def test_poses_seeded_and_deterministic():
    a = camera_poses_for_mesh(trimesh.creation.icosphere(1, 0.05), 10, 42)
    b = camera_poses_for_mesh(trimesh.creation.icosphere(1, 0.05), 10, np.random.default_rng(42))
    c = camera_poses_for_mesh(trimesh.creation.icosphere(1, 0.05), 10, 43)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_bad_arguments():
    with pytest.raises(ValueError):
        sample_camera_poses(np.zeros(3), 5, 0, distance=(0.9, 0.7))
    with pytest.raises(ValueError):
        sample_camera_poses(np.zeros(2), 5, 0)
    with pytest.raises(ValueError):
        view_directions(5, 0, spread="grid")  # type: ignore[arg-type]
    assert sample_camera_poses(np.zeros(3), 0, 0).shape == (0, 4, 4)
