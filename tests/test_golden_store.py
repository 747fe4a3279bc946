"""A store rendered and labelled with a fixed seed agrees with the one recorded in
tests/data/golden_store.npz, on any CPU: integers, strings and booleans exactly, floats within the
tolerances of tests/golden_store.py (why each: its docstring; docs/determinism.md)."""

from __future__ import annotations

import numpy as np
import pytest
from golden_store import (
    LABELS,
    N_SOURCE_GRASPS,
    SETTINGS,
    build,
    compare,
    load,
    read_arrays,
    source_meshes,
)
from pipeline_helpers import make_source

from acbins import se3
from acbins.conventions import Intrinsics
from acbins.render.backends import render_view
from acbins.render.raycast import RaycastRenderer


@pytest.fixture(scope="module")
def recorded():
    return load()


@pytest.fixture
def meshes(tmp_path, recorded):
    """The golden objects' scaled meshes, rebuilt from code in store order."""
    src = make_source(tmp_path / "src", n_grasps=N_SOURCE_GRASPS)
    return source_meshes(src, recorded["objects/id"])


def _copy(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: v.copy() for k, v in arrays.items()}


def test_same_seed_gives_the_recorded_arrays(tmp_path, client, recorded):
    out = build(tmp_path, client)
    got = read_arrays(out)
    meshes = source_meshes(tmp_path / "src", got["objects/id"])
    mismatches, as_sets = compare(got, recorded, meshes)
    assert not mismatches, "arrays differ from the recorded store:\n" + "\n".join(
        map(str, mismatches)
    )
    # On the recording machine's CPU the sampler makes the same choices; elsewhere it may not.
    print(f"views compared as point sets: {as_sets or 'none'}")


def test_the_recorded_arrays_agree_with_themselves(recorded, meshes):
    assert compare(_copy(recorded), recorded, meshes) == ([], [])


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_points_moved_by_a_millimetre_fail_naming_the_array(recorded, meshes, axis):
    got = _copy(recorded)
    got["views/points"][5, :, axis] += 1e-3  # one view, every valid point (n_points is 256)
    mismatches, _ = compare(got, recorded, meshes)
    assert [m.array for m in mismatches] == ["views/points"]
    m = mismatches[0]
    assert "view 5" in m.why and m.n_elements > 0
    assert 5e-4 < m.max_diff <= 1e-3 + 1e-6
    assert "views/points" in str(m) and "differ" in str(m)


def test_points_without_the_surface_meshes_are_compared_pointwise(recorded):
    got = _copy(recorded)
    got["views/points"][0, 0, 0] += 2e-5
    mismatches, as_sets = compare(got, recorded, meshes=None)
    assert [m.array for m in mismatches] == ["views/points"] and as_sets == ["view 0"]
    assert mismatches[0].n_elements == 1 and mismatches[0].max_diff == pytest.approx(2e-5, rel=0.1)


def test_last_bit_differences_pass(recorded, meshes):
    got = _copy(recorded)
    for name in ("views/points", "views/camera_pose", "views/grasps", "grasps/pose"):
        got[name] = np.nextafter(got[name], np.float32(np.inf))  # one ulp up, every element
    assert compare(got, recorded, meshes) == ([], [])


def test_another_farthest_point_subset_of_the_same_view_passes_as_a_set(recorded, meshes):
    """What another CPU may do: a different start or near-tie in the sampler gives other points
    of the same surface; those pass by the set rule, and a 1 mm shift of them still fails."""
    k = 2
    pose = recorded["views/camera_pose"][k].astype(np.float64)
    renderer = RaycastRenderer()
    try:
        pts, n = render_view(
            renderer, meshes[k // SETTINGS["views"]], pose, Intrinsics.from_fov(),
            SETTINGS["points"], np.random.default_rng(12345),
        )
    finally:
        renderer.close()
    assert n == recorded["views/n_points"][k]
    assert not np.allclose(pts, recorded["views/points"][k])  # another subset indeed
    got = _copy(recorded)
    got["views/points"][k] = pts
    assert compare(got, recorded, meshes) == ([], [f"view {k}"])
    got["views/points"][k, :, 2] += 1e-3
    mismatches, _ = compare(got, recorded, meshes)
    assert [m.array for m in mismatches] == ["views/points"]
    assert "off the object's surface" in mismatches[0].why


def test_a_subset_that_misses_part_of_the_view_fails(recorded, meshes):
    """Points on the surface but bunched in one part of it: the Hausdorff bound catches it."""
    k = 3
    got = _copy(recorded)
    pts = got["views/points"][k]
    keep = pts[np.argsort(pts[:, 0])[:64]]  # the quarter of the view furthest to the left
    got["views/points"][k] = np.resize(keep, pts.shape)
    mismatches, _ = compare(got, recorded, meshes)
    assert [m.array for m in mismatches] == ["views/points"]
    assert "Hausdorff" in mismatches[0].why


def test_exact_arrays_must_be_equal(recorded):
    got = _copy(recorded)
    got["grasps/source_index"][1, 3] += 1
    got["grasps/success"][0, 0] = ~got["grasps/success"][0, 0]
    got["objects/split"][2] = "train" if recorded["objects/split"][2] == "test" else "test"
    got["views/n_points"][4] -= 1
    names = {m.array: m for m in compare(got, recorded)[0]}
    assert set(names) == {
        "grasps/source_index", "grasps/success", "objects/split", "views/n_points"
    }
    assert names["grasps/source_index"].n_elements == 1
    assert names["grasps/source_index"].max_diff == 1
    assert names["views/n_points"].max_diff == 1


def test_floats_beyond_the_tolerance_fail(recorded):
    got = _copy(recorded)
    got["views/camera_pose"][0, 0, 3] += 1e-4
    got["grasps/pose"][2, 5, 1, 3] -= 1e-3
    got["objects/scale"][0] += 1e-4
    names = {m.array: m for m in compare(got, recorded)[0]}
    assert set(names) == {"views/camera_pose", "grasps/pose", "objects/scale"}
    assert names["grasps/pose"].max_diff == pytest.approx(1e-3, rel=1e-3)


def test_a_quaternion_of_the_other_sign_is_the_same_grasp(recorded):
    got = _copy(recorded)
    got["views/grasps"][:, :, 3:] *= -1
    assert compare(got, recorded)[0] == []
    got["views/grasps"][0, 0, 3] += 1e-3
    assert [m.array for m in compare(got, recorded)[0]] == ["views/grasps"]


def _approach_from_angles(pitch: float, yaw: float) -> np.ndarray:
    return np.array(
        [np.sin(pitch) * np.cos(yaw), np.sin(pitch) * np.sin(yaw), np.cos(pitch)]
    )


def _grasp7_with_approach(a: np.ndarray) -> np.ndarray:
    """A camera-frame grasp (translation 0) whose approach (rotation's third column) is ``a``."""
    z = a / np.linalg.norm(a)
    x = np.cross([0.0, 1.0, 0.0], z)
    if np.linalg.norm(x) < 1e-6:
        x = np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    return se3.pose_to_7(T)


def test_a_label_may_cross_a_bin_edge_only_where_the_angle_lies_on_it(recorded):
    edge_yaw = 2 * np.pi / LABELS.ny  # the edge between yaw bins 0 and 1
    want = _copy(recorded)
    got = _copy(recorded)
    name = f"labels/{LABELS.name}"
    # grasp (0, 0) sits on the edge (1e-7 rad above it); grasp (0, 1) in the middle of a bin
    want["views/grasps"][0, 0] = _grasp7_with_approach(_approach_from_angles(1.0, edge_yaw + 1e-7))
    want["views/grasps"][0, 1] = _grasp7_with_approach(_approach_from_angles(1.0, edge_yaw * 1.5))
    want[name][0, 0] = LABELS.label(se3.approach(se3.pose_from_7(want["views/grasps"][0, 0])))
    want[name][0, 1] = LABELS.label(se3.approach(se3.pose_from_7(want["views/grasps"][0, 1])))
    got["views/grasps"][0, :2] = want["views/grasps"][0, :2]
    got[name][0, :2] = want[name][0, :2]
    assert tuple(want[name][0, 0]) == (1, 1)

    got[name][0, 0] = (1, 0)  # across the edge it sits on: excused
    assert compare(got, want)[0] == []
    got[name][0, 1] = (1, 0)  # one bin over, far from an edge: a real difference
    mismatches = compare(got, want)[0]
    assert [m.array for m in mismatches] == [name] and mismatches[0].n_elements == 1
    got[name][0, 1] = want[name][0, 1]
    got[name][0, 0] = (1, 3)  # two bins over from an edge grasp: a real difference too
    assert [m.array for m in compare(got, want)[0]] == [name]


def test_missing_extra_and_reshaped_arrays_are_named(recorded):
    got = _copy(recorded)
    del got["objects/seed"]
    got["labels/y4p2"] = np.zeros((12, 20, 2), np.uint8)
    got["views/n_points"] = got["views/n_points"][:-1]
    mismatches = {m.array: m.why for m in compare(got, recorded)[0]}
    assert mismatches["objects/seed"] == "only in the recorded store"
    assert mismatches["labels/y4p2"] == "only in the new store"
    assert mismatches["views/n_points"].startswith("shape (11,)")
