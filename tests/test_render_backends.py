import subprocess
import sys

import numpy as np
import pytest
import trimesh

from acbins.conventions import Intrinsics
from acbins.render.backends import (
    BACKENDS,
    Renderer,
    make_renderer,
    render_view,
    render_views,
)
from acbins.render.cameras import aim_point, camera_poses_for_mesh
from acbins.se3 import look_at, transform_points

K = Intrinsics.from_fov()


@pytest.fixture(scope="module")
def sphere():
    mesh = trimesh.creation.icosphere(3, 0.06)
    mesh.apply_translation([0.02, 0.01, -0.03])
    return mesh


@pytest.fixture(scope="module")
def renderer():
    return make_renderer("raycast")


def test_factory_names(renderer):
    assert BACKENDS == ("raycast", "pyrender-egl", "pyrender-osmesa")
    assert isinstance(renderer, Renderer) and renderer.name == "raycast"
    with pytest.raises(ValueError, match="raycast"):
        make_renderer("blender")


def test_render_view_end_to_end(renderer, sphere):
    pose = camera_poses_for_mesh(sphere, 1, 0)[0]
    pts, n = render_view(renderer, sphere, pose, K, 1024, 0)
    assert pts.shape == (1024, 3) and pts.dtype == np.float32 and n == 1024
    assert (pts[:, 2] > 0.6).all()
    # camera-frame points mapped to the object frame lie on the sphere (facets: < 1 mm)
    obj = transform_points(pose, pts.astype(np.float64))
    r = np.linalg.norm(obj - aim_point(sphere), axis=1)
    assert np.abs(r - 0.06).max() < 1e-3
    # and on the half facing the camera
    assert ((obj - aim_point(sphere)) @ (pose[:3, 3] - aim_point(sphere)) > 0).all()
    assert len(np.unique(pts, axis=0)) == 1024


def test_missed_view_gives_zero_points(renderer, sphere):
    away = look_at(np.array([0.0, 0.0, 0.8]), np.array([0.0, 0.0, 2.0]), np.array([0, 1.0, 0]))
    pts, n = render_view(renderer, sphere, away, K, 1024, 0)
    assert n == 0 and not pts.any() and pts.shape == (1024, 3)


def test_small_object_is_padded(renderer):
    tiny = trimesh.creation.icosphere(2, 0.005)
    pose = camera_poses_for_mesh(tiny, 1, 1)[0]
    pts, n = render_view(renderer, tiny, pose, K, 1024, 0)
    assert 0 < n < 1024
    assert not pts[n:].any() and (pts[:n, 2] > 0).all()


def test_render_views_batch_matches_single_views(renderer, sphere):
    poses = camera_poses_for_mesh(sphere, 5, 3)
    pts, n = render_views(renderer, sphere, poses, K, 256, 9)
    assert pts.shape == (5, 256, 3) and n.dtype == np.int32 and (n == 256).all()
    children = np.random.default_rng(9).spawn(5)
    for i in range(5):
        one, k = render_view(renderer, sphere, poses[i], K, 256, children[i])
        np.testing.assert_array_equal(one, pts[i])
        assert k == n[i]
    again, _ = render_views(renderer, sphere, poses, K, 256, 9)
    np.testing.assert_array_equal(again, pts)
    other, _ = render_views(renderer, sphere, poses, K, 256, 10)
    assert not np.array_equal(other, pts)


def test_render_views_rejects_bad_poses(renderer, sphere):
    with pytest.raises(ValueError):
        render_views(renderer, sphere, np.eye(4), K, 16, 0)


def _run_python(code):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_importing_the_render_package_makes_no_gl_context():
    proc = _run_python(
        "import sys\n"
        "import acbins.render.backends, acbins.render.gl, acbins.render.acronym_reference\n"
        "import acbins.render.raycast, acbins.render.cameras, acbins.render.sampling\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('OpenGL', 'pyrender')))\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_second_gl_platform_in_one_process_is_refused():
    proc = _run_python(
        "import os\n"
        "os.environ['PYOPENGL_PLATFORM'] = 'egl'\n"
        "import OpenGL\n"
        "from acbins.render.backends import make_renderer\n"
        "from acbins.render.gl import GLUnavailableError\n"
        "try:\n"
        "    make_renderer('pyrender-osmesa')\n"
        "except GLUnavailableError as err:\n"
        "    print('refused:', err)\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("refused:") and "fresh process" in proc.stdout


def test_gl_depth_range_brackets_the_box():
    from acbins.render.gl import depth_range

    near, far = depth_range(np.array([0.7, 0.75, 0.9, 0.8]))
    assert 0.69 < near < 0.7 and 0.9 < far < 0.91
    assert depth_range(np.array([-0.2, 0.5]))[0] == pytest.approx(1e-3)  # never behind znear
    assert depth_range(np.array([-0.5, -0.1])) is None
