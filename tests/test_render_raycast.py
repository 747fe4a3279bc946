import numpy as np
import pytest
import trimesh

from acbins.conventions import Intrinsics
from acbins.render import raycast
from acbins.render.backproject import backproject, pixel_rays
from acbins.render.cameras import camera_poses_for_mesh
from acbins.render.raycast import RaycastRenderer, box_corners, pixel_window
from acbins.se3 import look_at, transform_points

K = Intrinsics.from_fov()


def box_depth(lo, hi, pose, k):
    """Analytic depth of an axis-aligned box (slab test), 0 where the pixel ray misses."""
    d = pixel_rays(k) @ pose[:3, :3].T
    o = pose[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (np.asarray(lo) - o) / d
        t2 = (np.asarray(hi) - o) / d
    tmin = np.nanmax(np.minimum(t1, t2), axis=1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=1)
    hit = (tmax >= tmin) & (tmax > 0)
    t = np.where(tmin > 0, tmin, tmax)
    return np.where(hit, t, 0.0).reshape(k.height, k.width)


@pytest.fixture(scope="module")
def renderer():
    return RaycastRenderer()


def test_box_matches_analytic_depth(renderer):
    size = np.array([0.12, 0.08, 0.2])
    box = trimesh.creation.box(size)
    poses = camera_poses_for_mesh(box, 12, np.random.default_rng(0))
    for pose in poses:
        got = renderer.depth(box, pose, K)
        want = box_depth(-size / 2, size / 2, pose, K)
        assert got.dtype == np.float32 and got.shape == (400, 400)
        hit_got, hit_want = got > 0, want > 0
        assert hit_want.sum() > 1000
        # pixel centres lying exactly on a silhouette edge may go either way
        assert (hit_got != hit_want).sum() <= 2
        both = hit_got & hit_want
        assert np.abs(got[both] - want[both]).max() < 1e-5  # 0.01 mm


def test_plane_facing_camera_has_constant_depth(renderer):
    plane = trimesh.Trimesh(
        vertices=[[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], faces=[[0, 1, 2], [0, 2, 3]]
    )
    pose = look_at(np.array([0.0, 0.0, 0.75]), np.zeros(3), np.array([0.0, 1.0, 0.0]))
    depth = renderer.depth(plane, pose, K)
    # depth is along the optical axis, not the ray length: constant over a fronto-parallel plane
    assert (depth > 0).all()
    np.testing.assert_allclose(depth, 0.75, atol=1e-6)
    # both faces of a triangle are hit: the plane from below
    below = look_at(np.array([0.0, 0.0, -0.75]), np.zeros(3), np.array([0.0, 1.0, 0.0]))
    np.testing.assert_allclose(renderer.depth(plane, below, K), 0.75, atol=1e-6)


def test_points_lie_on_the_visible_surface(renderer):
    mesh = trimesh.creation.annulus(r_min=0.02, r_max=0.05, height=0.1)
    poses = camera_poses_for_mesh(mesh, 6, np.random.default_rng(1))
    for pose in poses:
        pts_cam = backproject(renderer.depth(mesh, pose, K), K)
        assert len(pts_cam) > 500 and (pts_cam[:, 2] > 0).all()
        pick = np.random.default_rng(0).choice(len(pts_cam), 1500, replace=False)
        pts = transform_points(pose, pts_cam[pick].astype(np.float64))
        _, dist, tri = trimesh.proximity.closest_point(mesh, pts)
        assert dist.max() < 1e-3
        # the surface faces the camera where it was seen (outward normals of a closed mesh)
        facing = np.einsum("ij,ij->i", mesh.face_normals[tri], pose[:3, 3] - pts)
        assert (facing > 0).mean() > 0.99


def test_window_never_clips_hits(renderer, monkeypatch):
    mesh = trimesh.creation.icosphere(2, 0.07)
    mesh.apply_translation([0.02, -0.03, 0.01])
    poses = camera_poses_for_mesh(mesh, 8, np.random.default_rng(2))
    windowed = [renderer.depth(mesh, p, K) for p in poses]
    monkeypatch.setattr(raycast, "pixel_window", lambda pts, k: (0, k.width, 0, k.height))
    full = [RaycastRenderer().depth(mesh, p, K) for p in poses]
    for a, b in zip(windowed, full, strict=True):
        np.testing.assert_array_equal(a, b)


def test_window_cases():
    pts = np.array([[-0.1, -0.1, 1.0], [0.1, 0.1, 1.0]])
    u0, u1, v0, v1 = pixel_window(pts, K)
    assert u0 <= 200 - 75 and u1 >= 200 + 75 and v0 <= 125 and v1 >= 275
    assert (u1 - u0) < 160
    assert pixel_window(-pts, K) is None  # all behind the camera
    assert pixel_window(np.array([[0, 0, -1.0], [0, 0, 1.0]]), K) == (0, 400, 0, 400)
    assert pixel_window(pts + np.array([5.0, 0, 0]), K) is None  # off to the side


def test_behind_and_away(renderer):
    mesh = trimesh.creation.icosphere(2, 0.05)
    away = look_at(np.array([0.0, 0.0, 0.8]), np.array([0.0, 0.0, 2.0]), np.array([0, 1.0, 0]))
    assert not renderer.depth(mesh, away, K).any()


def test_camera_inside_sees_all_around(renderer):
    room = trimesh.creation.box((2.0, 2.0, 2.0))
    pose = look_at(np.array([0.1, 0.0, 0.2]), np.array([0.5, 0.3, 0.0]), np.array([0, 0, 1.0]))
    depth = renderer.depth(room, pose, K)
    assert (depth > 0).all()
    np.testing.assert_allclose(depth, box_depth([-1] * 3, [1] * 3, pose, K), atol=1e-5)


def test_scene_cached_per_mesh_and_refreshed_on_change(renderer):
    mesh = trimesh.creation.icosphere(2, 0.05)
    pose = camera_poses_for_mesh(mesh, 1, 0)[0]
    a = renderer.depth(mesh, pose, K)
    prepared = renderer._prepared
    renderer.depth(mesh, pose, K)
    assert renderer._prepared is prepared
    mesh.vertices = mesh.vertices * 1.5  # bigger sphere, nearer surface
    b = renderer.depth(mesh, pose, K)
    assert renderer._prepared is not prepared
    assert (b > 0).sum() > (a > 0).sum()
    other = trimesh.creation.box((0.1, 0.1, 0.1))
    renderer.depth(other, pose, K)
    assert renderer._prepared.ref() is other


def test_box_corners():
    c = box_corners(np.array([[0, 1, 2], [3, 5, 7.0]]))
    assert c.shape == (8, 3)
    assert {tuple(x) for x in c} == {(x, y, z) for x in (0, 3) for y in (1, 5) for z in (2, 7)}


def test_empty_mesh_is_an_error(renderer):
    with pytest.raises(ValueError, match="no faces"):
        renderer.depth(trimesh.Trimesh(), np.eye(4), K)
