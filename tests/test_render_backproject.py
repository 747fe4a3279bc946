import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acbins.conventions import Intrinsics
from acbins.render.backproject import backproject, pixel_rays, project


def test_default_intrinsics_are_acronyms():
    k = Intrinsics.from_fov()
    assert (k.width, k.height, k.cx, k.cy) == (400, 400, 200.0, 200.0)
    assert k.fx == pytest.approx(746.41, abs=0.01)


def test_backproject_uses_pixel_centres_and_axis_depth():
    k = Intrinsics(width=4, height=3, fx=2.0, fy=4.0, cx=2.0, cy=1.5)
    depth = np.zeros((3, 4), dtype=np.float32)
    depth[0, 3] = 2.0  # row v=0, column u=3
    depth[2, 0] = 1.0
    pts = backproject(depth, k)
    assert pts.dtype == np.float32 and pts.shape == (2, 3)
    # row-major order: (v=0, u=3) first
    np.testing.assert_allclose(pts[0], [(3.5 - 2.0) * 2.0 / 2.0, (0.5 - 1.5) * 2.0 / 4.0, 2.0])
    np.testing.assert_allclose(pts[1], [(0.5 - 2.0) * 1.0 / 2.0, (2.5 - 1.5) * 1.0 / 4.0, 1.0])


def test_centre_pixels_of_even_image_are_symmetric():
    k = Intrinsics.from_fov(400, 400, 30.0)
    depth = np.zeros((400, 400), dtype=np.float32)
    depth[199, 199] = depth[200, 200] = 0.8
    pts = backproject(depth, k)
    # with the half-pixel offset the two pixels straddling the centre mirror each other
    np.testing.assert_allclose(pts[0, :2], -pts[1, :2], rtol=1e-6)
    assert abs(pts[0, 0]) == pytest.approx(0.5 * 0.8 / k.fx, rel=1e-5)


def test_backproject_skips_empty_and_non_finite():
    k = Intrinsics.from_fov(8, 6, 40.0)
    depth = np.full((6, 8), np.nan, dtype=np.float32)
    depth[1, 1] = 0.0
    depth[2, 2] = np.inf
    depth[3, 3] = -1.0
    depth[4, 4] = 0.5
    pts = backproject(depth, k)
    assert pts.shape == (1, 3) and pts[0, 2] == pytest.approx(0.5)
    assert backproject(np.zeros((6, 8)), k).shape == (0, 3)


def test_backproject_shape_mismatch():
    with pytest.raises(ValueError, match="shape"):
        backproject(np.zeros((5, 5)), Intrinsics.from_fov(8, 6))


@settings(max_examples=30, deadline=None)
@given(
    w=st.integers(2, 64),
    h=st.integers(2, 64),
    fov=st.floats(10.0, 120.0),
    z=st.floats(0.05, 5.0),
)
def test_project_inverts_backproject(w, h, fov, z):
    k = Intrinsics.from_fov(w, h, fov)
    depth = np.full((h, w), z, dtype=np.float32)
    uv = project(backproject(depth, k), k)
    v, u = np.mgrid[0:h, 0:w]
    np.testing.assert_allclose(uv[:, 0], u.ravel() + 0.5, atol=1e-3)
    np.testing.assert_allclose(uv[:, 1], v.ravel() + 0.5, atol=1e-3)


def test_pixel_rays_match_backprojection_at_unit_depth():
    k = Intrinsics.from_fov(20, 10, 50.0)
    rays = pixel_rays(k, 3, 9, 2, 7)
    assert rays.shape == (5 * 6, 3)
    depth = np.zeros((10, 20), dtype=np.float32)
    depth[2:7, 3:9] = 1.0
    np.testing.assert_allclose(rays, backproject(depth, k), atol=1e-6)
    np.testing.assert_array_equal(rays[:, 2], 1.0)
