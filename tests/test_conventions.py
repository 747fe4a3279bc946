"""The conventions recorded in code equal DESIGN.md's."""

from __future__ import annotations

import json

import numpy as np
import pytest

from acbins import conventions as c


def test_default_intrinsics_match_acronym():
    k = c.Intrinsics.from_fov()
    assert (k.width, k.height) == (400, 400)
    assert k.fx == pytest.approx(746.41, abs=0.005) and k.fy == k.fx
    assert (k.cx, k.cy) == (200.0, 200.0)


def test_control_points_are_symmetric_about_the_approach_axis():
    flip = np.diag([-1.0, -1.0, 1.0])  # 180 degrees about +z swaps the fingers
    p = c.CONTROL_POINTS
    swapped = p[[0, 1, 3, 2, 5, 4]]
    np.testing.assert_allclose(p @ flip.T, swapped, atol=1e-12)


def test_opencv_to_opengl_flips_y_and_z():
    np.testing.assert_array_equal(np.diag(c.OPENCV_TO_OPENGL), [1, -1, -1, 1])


def test_record_is_json_and_complete():
    rec = json.loads(json.dumps(c.record()))
    assert rec["camera_axes"] == "opencv" and rec["yaw_convention"] == "atan2_mod_2pi"
    assert rec["fingertip_offset_m"] == 0.1034 and rec["max_opening_m"] == 0.08


@pytest.mark.parametrize("bad", [(0, 400, 30), (400, 400, 0), (400, 400, 180)])
def test_bad_intrinsics_are_refused(bad):
    with pytest.raises(ValueError):
        c.Intrinsics.from_fov(*bad)
