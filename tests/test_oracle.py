"""The grasp oracle on shapes whose answer is known by hand, and against Acronym's FleX labels."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from acbins import se3
from acbins.conventions import FINGERTIP_OFFSET, MAX_OPENING
from acbins.grasps.agreement import confusion
from acbins.grasps.oracle import GraspOracle, Reason, label_grasps
from acbins.gripper import closing_region, symmetric_poses

Z = np.array([0.0, 0.0, 1.0])


def grasp(R: np.ndarray, tcp) -> np.ndarray:
    """The pose whose fingertip centre is at ``tcp`` (object frame) with rotation ``R``."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(tcp, float) - FINGERTIP_OFFSET * R[:, 2]
    return T


def rot_z(angle: float) -> np.ndarray:
    return se3.rotation_about(Z, angle)


@pytest.fixture(scope="module")
def slab() -> trimesh.Trimesh:
    """0.04 m thick along x, 0.2 m along y and z, centred at the origin."""
    return trimesh.creation.box((0.04, 0.2, 0.2))


@pytest.fixture(scope="module")
def slab_oracle(slab) -> GraspOracle:
    return GraspOracle(slab)


@pytest.fixture(scope="module")
def ball() -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=4, radius=0.03)


def test_grasp_across_the_thin_side_succeeds(slab_oracle):
    # approach +z from below the slab, fingertip centre 2 cm inside its bottom edge
    r = slab_oracle.evaluate(grasp(np.eye(3), [0.0, 0.0, -0.08])[None])
    assert r.success[0] and r.reason[0] == Reason.OK
    np.testing.assert_allclose(r.width, [0.04], atol=1e-9)
    np.testing.assert_allclose(r.contacts[0, :, 0], [-0.02, 0.02], atol=1e-9)
    np.testing.assert_allclose(np.abs(r.normals[0, :, 0]), [1.0, 1.0], atol=1e-12)
    # the contact is the middle of the pads (a flat face touches all of a pad at once)
    np.testing.assert_allclose(r.contacts[0, :, 1], 0.0, atol=1e-9)


def test_grasp_across_the_wide_side_collides(slab_oracle):
    r = slab_oracle.evaluate(grasp(rot_z(np.pi / 2), [0.0, 0.0, -0.08])[None])
    assert r.reason[0] == Reason.COLLISION and not r.success[0]
    assert np.isnan(r.width[0]) and np.isnan(r.contacts[0]).all()


def test_palm_pushed_into_the_object_collides(slab_oracle):
    # fingertip centre 5 cm inside the slab: the palm top (3.7 cm below it) is inside too
    r = slab_oracle.evaluate(grasp(np.eye(3), [0.0, 0.0, -0.05])[None])
    assert r.reason[0] == Reason.COLLISION


def test_gripper_wholly_inside_a_closed_object_collides():
    big = trimesh.creation.box((0.5, 0.5, 0.5))
    oracle = GraspOracle(big)
    assert oracle.oriented
    r = oracle.evaluate(grasp(np.eye(3), [0.0, 0.0, 0.0])[None])
    assert r.reason[0] == Reason.COLLISION
    # the same with the faces wound inward (negative volume): still inside
    flipped = trimesh.Trimesh(big.vertices, big.faces[:, ::-1], process=False)
    assert GraspOracle(flipped).evaluate(grasp(np.eye(3), [0.0, 0.0, 0.0])[None]).reason[0] == 1


def test_small_part_inside_a_finger_collides():
    # a 3 mm ball in the +x finger, and the slab between the pads as in the good grasp
    slab = trimesh.creation.box((0.04, 0.2, 0.2))
    tcp = np.array([0.0, 0.0, -0.08])
    pebble = trimesh.creation.icosphere(subdivisions=1, radius=0.003)
    pebble.apply_translation(tcp + np.array([0.05, 0.0, -0.01]))
    two = trimesh.util.concatenate([slab, pebble])
    assert GraspOracle(slab).evaluate(grasp(np.eye(3), tcp)[None]).reason[0] == Reason.OK
    assert GraspOracle(two).evaluate(grasp(np.eye(3), tcp)[None]).reason[0] == Reason.COLLISION


def test_grasps_that_hold_nothing_miss(slab_oracle):
    poses = np.stack(
        [
            grasp(np.eye(3), [1.0, 1.0, 1.0]),  # far away
            grasp(np.eye(3), [0.0, 0.0, -0.13]),  # pads close just below the slab
            grasp(np.eye(3), [0.0, 0.15, -0.05]),  # beside it, the slab past the pads' side
        ]
    )
    r = slab_oracle.evaluate(poses)
    np.testing.assert_array_equal(r.reason, [Reason.NO_CONTACT] * 3)
    assert not r.success.any()


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_sphere_through_its_centre_succeeds_in_any_orientation(ball, seed):
    rng = np.random.default_rng(seed)
    R = se3.random_rotations(rng, 8)
    poses = np.stack([grasp(r, [0.0, 0.0, 0.0]) for r in R])
    res = GraspOracle(ball).evaluate(poses)
    assert res.success.all(), res.reason
    assert np.all((res.width > 0.057) & (res.width <= 0.06 + 1e-9))


def test_sphere_off_axis_fails_the_friction_cone(ball):
    # shifted 2.5 cm along the grasp's y: the pad's outermost ray (7 mm from its middle) meets
    # the sphere at 1.8 cm from the closing line, a normal 37 degrees off it
    off = grasp(np.eye(3), [0.0, 0.025, 0.0])
    further = grasp(np.eye(3), [0.0, 0.032, 0.0])  # 56 degrees
    strict = GraspOracle(ball, friction=0.5).evaluate(np.stack([off, further]))
    np.testing.assert_array_equal(strict.reason, [Reason.FRICTION, Reason.FRICTION])
    assert np.isfinite(strict.width).all()  # both pads did touch
    loose = GraspOracle(ball, friction=1.0).evaluate(np.stack([off, further]))
    np.testing.assert_array_equal(loose.reason, [Reason.OK, Reason.FRICTION])


def test_cylinder_side_and_top_grasps_succeed():
    cyl = trimesh.creation.cylinder(radius=0.025, height=0.15, sections=64)
    side = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # approach +x
    top = np.diag([1.0, -1.0, -1.0])  # approach -z, closing along x
    poses = np.stack([grasp(side, [0.0, 0.0, 0.02]), grasp(top, [0.0, 0.0, 0.055])])
    r = GraspOracle(cyl).evaluate(poses)
    assert r.success.all(), r.reason
    np.testing.assert_allclose(r.width, 0.05, atol=1e-3)


def _random_grasps_near(mesh: trimesh.Trimesh, seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    R = se3.random_rotations(rng, n)
    tcp = pts + rng.normal(scale=0.01, size=(n, 3))
    return np.stack([grasp(r, c) for r, c in zip(R, tcp, strict=True)])


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_rolling_half_a_turn_gives_the_same_answer(seed):
    cyl = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=48)
    oracle = GraspOracle(cyl)
    poses = _random_grasps_near(cyl, seed, 200)
    a = oracle.evaluate(poses)
    b = oracle.evaluate(symmetric_poses(poses))
    np.testing.assert_array_equal(a.reason, b.reason)
    # the fingers swapped, so did their contacts
    np.testing.assert_allclose(a.contacts, b.contacts[:, ::-1], atol=1e-9)
    assert len(np.unique(a.reason)) >= 2  # the sample is not all one answer


def test_invalid_poses_are_reported_and_do_not_spoil_the_batch(slab_oracle):
    good = grasp(np.eye(3), [0.0, 0.0, -0.08])
    scaled = good.copy()
    scaled[:3, :3] *= 1.1
    bottom = good.copy()
    bottom[3, 0] = 0.5
    nan = good.copy()
    nan[0, 3] = np.nan
    r = slab_oracle.evaluate(np.stack([good, scaled, bottom, nan, good]))
    np.testing.assert_array_equal(r.reason, [0, 4, 4, 4, 0])
    np.testing.assert_array_equal(r.success, [True, False, False, False, True])


def test_batches_chunks_and_single_grasps_agree(ball):
    poses = _random_grasps_near(ball, 7, 60)
    whole = GraspOracle(ball).evaluate(poses)
    chunked = GraspOracle(ball, chunk_size=7).evaluate(poses)
    np.testing.assert_array_equal(whole.reason, chunked.reason)
    np.testing.assert_array_equal(whole.width, chunked.width)
    oracle = GraspOracle(ball)
    single = np.array([oracle.evaluate(p[None]).reason[0] for p in poses[:10]])
    np.testing.assert_array_equal(single, whole.reason[:10])
    assert sum(whole.counts().values()) == len(poses)
    np.testing.assert_array_equal(label_grasps(ball, poses), whole.success)
    assert len(oracle.evaluate(np.zeros((0, 4, 4)))) == 0


def test_open_meshes_work(slab):
    # drop the two triangles of the +y face: no longer watertight
    keep = slab.face_normals[:, 1] < 0.5
    open_box = trimesh.Trimesh(slab.vertices, slab.faces[keep], process=False)
    assert not open_box.is_watertight
    oracle = GraspOracle(open_box)
    assert not oracle.oriented
    r = oracle.evaluate(
        np.stack([grasp(np.eye(3), [0.0, 0.0, -0.08]), grasp(rot_z(np.pi / 2), [0.0, 0.0, -0.08])])
    )
    np.testing.assert_array_equal(r.reason, [Reason.OK, Reason.COLLISION])


def test_min_width_and_arguments(slab):
    pose = grasp(np.eye(3), [0.0, 0.0, -0.08])[None]
    assert GraspOracle(slab, min_width=0.05).evaluate(pose).reason[0] == Reason.TOO_NARROW
    # a narrower opening: the 4 cm slab no longer fits between the fingers
    assert GraspOracle(slab, opening=0.035).evaluate(pose).reason[0] == Reason.COLLISION
    with pytest.raises(ValueError, match="shape"):
        GraspOracle(slab).evaluate(np.eye(4))
    with pytest.raises(TypeError):
        GraspOracle(slab.vertices)
    for kw in ({"friction": 0.0}, {"friction": float("nan")}, {"opening": 0.1}, {"min_width": 1}):
        with pytest.raises(ValueError):
            GraspOracle(slab, **kw)
    with pytest.raises(ValueError, match="faces"):
        GraspOracle(trimesh.Trimesh())


def test_input_mesh_is_not_modified(slab):
    before = slab.vertices.copy()
    oracle = GraspOracle(slab)
    oracle.evaluate(grasp(np.eye(3), [0.0, 0.0, -0.08])[None])
    np.testing.assert_array_equal(slab.vertices, before)
    assert oracle.mesh is not slab


def _load_acronym(path):
    with h5py.File(path, "r") as f:
        poses = f["grasps/transforms"][()]
        flex = f["grasps/qualities/flex/object_in_gripper"][()].astype(bool)
        mesh_file = f["object/file"][()].decode()
        scale = float(f["object/scale"][()])
    mesh = trimesh.load(path.parents[1] / mesh_file, force="mesh")
    mesh.apply_scale(scale)
    return mesh, poses, flex


def test_agreement_with_flex_on_the_acronym_mug(acronym_sample_file):
    mesh, poses, flex = _load_acronym(acronym_sample_file)
    assert poses.shape == (2000, 4, 4) and flex.sum() == 1290
    res = GraspOracle(mesh).evaluate(poses)
    c = confusion(res.success, flex)
    # better than always answering "success", and better than a coin with the same rate
    assert c.accuracy > c.reference_positive_rate + 0.02
    assert c.precision > c.reference_positive_rate + 0.02
    assert c.recall > 0.85
    # FleX's successes are grasps that close on the object: the frames and the gripper agree
    ok_geometry = np.isin(res.reason[flex], [Reason.OK, Reason.FRICTION])
    assert ok_geometry.mean() > 0.99
    # contacts lie on the surface, between the pads
    sel = np.flatnonzero(np.isfinite(res.width))[:200]
    d = trimesh.proximity.signed_distance(mesh, res.contacts[sel].reshape(-1, 3))
    assert np.abs(d).max() < 1e-6
    assert np.all(res.width[sel] <= MAX_OPENING)
    local = se3.transform_points(se3.inverse(poses[sel]), res.contacts[sel])
    lower, upper = closing_region()
    assert np.all((local >= lower - 1e-9) & (local <= upper + 1e-9))
