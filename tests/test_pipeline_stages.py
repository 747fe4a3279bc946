import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from pipeline_helpers import random_grasps, shape_mesh

from acbins import se3
from acbins.pipeline.stages import (
    NothingVisibleError,
    camera_frame_grasps,
    render_object,
    select_grasps,
    transform_grasps,
)
from acbins.render.backends import make_renderer
from acbins.store.schema import RenderSettings

SETTINGS = RenderSettings(views=6, grasps=40, points=128, width=96, height=96, backend="raycast")


@pytest.fixture(scope="module")
def renderer():
    return make_renderer("raycast")


@pytest.fixture(scope="module")
def box():
    m = shape_mesh("Box")
    m.apply_scale(0.01)
    return m


def test_rendered_points_lie_on_the_surface_facing_the_camera(box, renderer):
    r = render_object(box, SETTINGS, 123, renderer)
    assert r.camera_pose.dtype == np.float32 and r.points.dtype == np.float32
    assert r.camera_pose.shape == (6, 4, 4) and r.points.shape == (6, 128, 3)
    assert (r.n_points == 128).all()
    for v in range(6):
        p_cam = r.points[v].astype(np.float64)
        assert (p_cam[:, 2] > 0).all()  # in front of the camera
        p_obj = se3.transform_points(r.camera_pose[v].astype(np.float64), p_cam)
        _, dist, tri = trimesh.proximity.closest_point(box, p_obj)
        assert dist.max() < 1e-3
        eye = r.camera_pose[v, :3, 3].astype(np.float64)
        facing = np.einsum("ij,ij->i", box.face_normals[tri], eye - p_obj)
        assert (facing > 0).mean() > 0.99  # box edges may pick the neighbouring face


def test_render_is_deterministic_in_the_seed(box, renderer):
    a = render_object(box, SETTINGS, 5, renderer)
    b = render_object(box, SETTINGS, 5, renderer)
    c = render_object(box, SETTINGS, 6, renderer)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.camera_pose, b.camera_pose)
    assert not np.array_equal(a.camera_pose, c.camera_pose)


def test_cameras_aim_at_the_box_centre_from_the_distance_range(box, renderer):
    r = render_object(box, SETTINGS, 9, renderer)
    centre = box.bounds.mean(axis=0)
    to_centre = centre - r.camera_pose[:, :3, 3]
    d = np.linalg.norm(to_centre, axis=1)
    assert ((d > 0.7 - 1e-5) & (d < 0.9 + 1e-5)).all()
    assert np.allclose(to_centre / d[:, None], r.camera_pose[:, :3, 2], atol=1e-5)


def test_a_mesh_no_view_sees_is_an_error(renderer):
    tiny = shape_mesh("Tiny")
    tiny.apply_scale(0.01)
    with pytest.raises(NothingVisibleError, match="no view sees the mesh"):
        render_object(tiny, SETTINGS, 0, renderer)


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 50), st.integers(0, 120), st.integers(0, 1000))
def test_select_grasps(n, g, seed):
    idx = select_grasps(n, g, np.random.default_rng(seed))
    assert idx.shape == (g,) and idx.min(initial=0) >= 0 and idx.max(initial=0) < n
    counts = np.bincount(idx, minlength=n)
    if g <= n:
        assert counts.max(initial=0) <= 1  # distinct
    else:
        assert counts.min() >= g // n and counts.max() <= -(-g // n)  # all, evenly repeated
    first = idx[: min(g, n)]
    assert len(np.unique(first)) == len(first)  # every grasp once before any twice


def test_transform_keeps_a_seeded_subset_with_labels():
    rng = np.random.default_rng(0)
    T = random_grasps(rng, 100, np.zeros(3))
    success = rng.random(100) < 0.5
    cams = se3.look_at(rng.normal(size=(4, 3)), np.zeros(3), np.array([0.0, 0.0, 1.0]))
    cams = cams.astype(np.float32)
    g = transform_grasps(T, success, cams, 30, 11)
    assert g.pose.shape == (30, 4, 4) and g.grasps7.shape == (4, 30, 7)
    assert len(np.unique(g.source_index)) == 30
    assert np.array_equal(g.pose, T[g.source_index].astype(np.float32))
    assert np.array_equal(g.success, success[g.source_index])
    again = transform_grasps(T, success, cams, 30, 11)
    assert np.array_equal(again.source_index, g.source_index)
    assert np.array_equal(again.grasps7, g.grasps7)
    few = transform_grasps(T[:7], success[:7], cams, 30, 11)
    assert sorted(set(few.source_index.tolist())) == list(range(7))


def test_camera_frame_grasps_equal_inverse_camera_times_pose():
    rng = np.random.default_rng(1)
    cams = se3.look_at(rng.normal(size=(5, 3)), np.zeros(3), np.array([0.0, 0.0, 1.0]))
    cams = cams.astype(np.float32)
    pose = random_grasps(rng, 8, np.zeros(3)).astype(np.float32)
    g7 = camera_frame_grasps(cams, pose)
    want = se3.inverse(cams.astype(np.float64))[:, None] @ pose.astype(np.float64)[None]
    got = se3.pose_from_7(g7)
    assert g7.dtype == np.float32
    assert np.abs(got - want).max() < 1e-6
    assert (g7[..., 3] >= 0).all()
