"""`acbins.pick`: the scene builder, the environment-collision filter, the collision-free bins,
the camera's segmentation, the arm's reachability and one executed grasp."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from acbins.bins import BinSpec
from acbins.conventions import FINGERTIP_OFFSET
from acbins.pick import envcollide as E
from acbins.pick import scene as S
from acbins.pick.freebins import free_bins, free_fraction

BOX = trimesh.creation.box((0.05, 0.05, 0.10))  # a 5 x 5 x 10 cm block, centred at its origin


def _scene(kind: str, yaw: float = 0.0) -> S.PickScene:
    pose = S.placed_pose(BOX.vertices, np.eye(3), yaw)
    return S.make_scene(kind, BOX.vertices, pose, yaw)


def topdown_grasp(scene: S.PickScene, depth: float = 0.02) -> np.ndarray:
    """A top-down grasp (approach -z, closing along y: the palm's width across the cell) whose
    fingertip centre is ``depth`` below the top."""
    top = S.world_bounds(BOX.vertices, scene.object_pose)[1, 2]
    G = np.eye(4)
    G[:3, :3] = np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    G[:3, 3] = [0.0, 0.0, top - depth + FINGERTIP_OFFSET]
    return G


def front_grasp(scene: S.PickScene) -> np.ndarray:
    """A horizontal grasp from the robot's side (approach +x), fingers closing along y, at the
    block's mid-height."""
    b = S.world_bounds(BOX.vertices, scene.object_pose)
    G = np.eye(4)
    G[:3, :3] = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    G[:3, 3] = [-FINGERTIP_OFFSET, 0.0, b[:, 2].mean()]
    return G


def test_placed_pose_rests_on_the_plane_centred():
    pose = S.placed_pose(BOX.vertices, np.eye(3), 72.0)
    b = S.world_bounds(BOX.vertices, pose)
    assert b[0, 2] == pytest.approx(0.0, abs=1e-12)
    assert b[:, :2].mean(axis=0) == pytest.approx([0.0, 0.0], abs=1e-12)
    assert np.allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3))


def test_table_is_one_slab_below_the_object():
    sc = _scene("table")
    (slab,) = sc.boxes
    assert slab.centre[2] + slab.extents[2] / 2 == pytest.approx(0.0)
    # the robot stands beyond the table's near edge, facing +x
    assert sc.robot_base[0, 3] < slab.centre[0] - slab.extents[0] / 2


def test_shelf_cell_is_sized_to_the_object():
    p = S.ShelfParams()
    sc = _scene("shelf")
    boxes = {b.name: b for b in sc.boxes}
    assert set(boxes) == {"board", "top", "back", "side_neg_y", "side_pos_y"}
    top = boxes["top"]
    assert top.centre[2] - top.extents[2] / 2 == pytest.approx(0.10 + p.clearance)
    back = boxes["back"]
    assert back.centre[0] - back.extents[0] / 2 == pytest.approx(0.025 + p.back_gap)
    board = boxes["board"]
    assert board.centre[2] + board.extents[2] / 2 == pytest.approx(0.0)
    # open toward the robot: nothing in front of the board's near edge
    front = board.centre[0] - board.extents[0] / 2
    assert all(b.centre[0] - b.extents[0] / 2 >= front - 1e-12 for b in sc.boxes)
    d = S.PickScene.from_dict(sc.as_dict())
    assert d.boxes == sc.boxes and np.allclose(d.object_pose, sc.object_pose)


def test_unknown_scene_is_refused():
    with pytest.raises(ValueError, match="table, shelf"):
        S.make_scene("bin", BOX.vertices, np.eye(4))


def test_box_overlap_on_known_cases():
    R = np.eye(3)[None]
    h = np.array([[0.05, 0.05, 0.05]])
    cB, hB = np.array([[0.0, 0.0, 0.0]]), np.array([[0.05, 0.05, 0.05]])
    assert E.obb_aabb_overlap(np.array([[0.09, 0, 0]]), R, h, cB, hB, 0.0)[0, 0]
    assert not E.obb_aabb_overlap(np.array([[0.11, 0, 0]]), R, h, cB, hB, 0.0)[0, 0]
    # turned 45 degrees about z its corner reaches 0.0707 m: at x = 0.115 it touches nothing,
    # at 0.11 its corner enters the other box (axis-aligned it would not)
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    Rz = np.array([[[c, -s, 0], [s, c, 0], [0, 0, 1]]])
    assert E.obb_aabb_overlap(np.array([[0.11, 0, 0]]), Rz, h, cB, hB, 0.0)[0, 0]
    assert not E.obb_aabb_overlap(np.array([[0.125, 0, 0]]), Rz, h, cB, hB, 0.0)[0, 0]


def test_topdown_grasp_removed_in_the_shelf_kept_on_the_table():
    for kind, collides in (("shelf", True), ("table", False)):
        sc = _scene(kind)
        hit = E.env_collisions(topdown_grasp(sc)[None], *S.box_arrays(sc.boxes))
        assert bool(hit[0]) is collides, kind


def test_front_grasp_free_in_the_shelf_and_grasps_into_the_support_removed():
    sc = _scene("shelf")
    boxes = S.box_arrays(sc.boxes)
    assert not E.env_collisions(front_grasp(sc)[None], *boxes)[0]
    low = front_grasp(sc)
    low[2, 3] = 0.005  # the fingers' lower half inside the board
    assert E.env_collisions(low[None], *boxes)[0]


def test_the_approach_path_counts():
    """In a taller shelf a top-down grasp's hand fits under the top board where it stands, but
    its way down from the stand-off goes through the board: removed, and kept without it."""
    pose = S.placed_pose(BOX.vertices, np.eye(3), 0.0)
    sc = S.make_scene("shelf", BOX.vertices, pose, shelf=S.ShelfParams(clearance=0.09))
    boxes = S.box_arrays(sc.boxes)
    G = topdown_grasp(sc)  # its highest point, the hand's base, 0.183 m up; the board at 0.19
    assert not E.env_collisions(G[None], *boxes, standoff=0.0, steps=1)[0]
    assert E.env_collisions(G[None], *boxes)[0]
    pre = E.pregrasp(G[None])[0]
    assert np.allclose(pre[:3, 3], G[:3, 3] - E.STANDOFF * G[:3, 2])


def _cloud(sc: S.PickScene) -> np.ndarray:
    """A camera-frame cloud of the block's visible side (for the bins' centroid)."""
    b = S.world_bounds(BOX.vertices, sc.object_pose)
    g = np.linspace(0, 1, 8)
    y, z = np.meshgrid(b[0, 1] + g * np.ptp(b[:, 1]), b[0, 2] + g * np.ptp(b[:, 2]))
    w = np.stack([np.full(y.size, b[0, 0]), y.ravel(), z.ravel()], axis=1)
    cam = sc.camera_pose
    return (w - cam[:3, 3]) @ cam[:3, :3]


def test_collision_free_bins_follow_the_geometry():
    spec = BinSpec(8, 4)
    found = {}
    for kind in ("table", "shelf"):
        sc = _scene(kind)
        pts = _cloud(sc)
        cam = sc.camera_pose
        down = int(spec.topdown_bin(cam[:3, :3].T @ np.array([0.0, 0.0, -1.0])))
        free = free_bins(spec, sc, pts)
        assert (down in free) is (kind == "table"), kind
        frac = free_fraction(spec, sc, pts)
        assert frac.shape == (spec.n_bins,) and ((frac >= 0) & (frac <= 1)).all()
        found[kind] = set(free.tolist())
    # the shelf only takes bins away, and leaves those into its open front (pitch bin 0: within
    # 45 degrees of the camera's axis, which looks in from the robot's side)
    assert found["shelf"] < found["table"]
    assert found["shelf"] and all(b < spec.ny for b in found["shelf"])


def test_segmentation_removes_the_support_not_the_object():
    from acbins.pick.camera import object_cloud, render_cloud, segment
    from acbins.render.raycast import RaycastRenderer

    sc = _scene("shelf")
    r = RaycastRenderer()
    every = render_cloud(BOX, sc, r)
    obj = object_cloud(BOX, sc, r)
    assert 50 < len(obj) < len(every)
    cam = sc.camera_pose
    w = obj @ cam[:3, :3].T + cam[:3, 3]
    b = S.world_bounds(BOX.vertices, sc.object_pose)
    assert (w >= b[0] - 1e-3).all() and (w <= b[1] + 1e-3).all()  # all on the block
    assert segment(every, sc).sum() == len(obj)


arm_mod = pytest.importorskip("acbins.pick.arm")


def _arm(kind: str = "table"):
    try:
        arm_mod.urdf_path()
    except arm_mod.ArmUnavailable as e:
        pytest.skip(str(e))
    sc = _scene(kind)
    return arm_mod.PandaArm(sc.robot_base, sc.boxes), sc


def test_ik_reaches_a_known_pose_and_not_a_far_one():
    arm, sc = _arm()
    q = np.array([0.3, 0.2, -0.2, -2.0, 0.1, 2.2, 0.5])  # inside every limit
    target = arm.fk(q)
    q_sol, ok = arm.solve(target)
    assert ok
    assert np.allclose(arm.fk(q_sol)[:3, 3], target[:3, 3], atol=arm.pos_tol)
    assert (q_sol >= arm.lower).all() and (q_sol <= arm.upper).all()
    far = target.copy()
    far[:3, 3] = sc.robot_base[:3, 3] + [1.4, 0.0, 0.3]  # past the Panda's 0.855 m reach
    assert not arm.reach(far, E.pregrasp(far[None])[0]).ok


def test_topdown_grasp_on_the_table_is_reachable_and_the_arm_is_checked_against_it():
    arm, sc = _arm()
    G = topdown_grasp(sc)
    r = arm.reach(G, E.pregrasp(G[None])[0])
    assert r.ok, r.why
    assert not arm.collides(r.q_grasp) and not arm.collides(r.q_pre)
    # shoulder forward, forearm down: the wrist goes through the table top
    assert arm.collides(np.array([0.0, 1.7, 0.0, -1.5, 0.0, 1.5, 0.785]))
    assert arm.fk(np.array([0.0, 1.7, 0.0, -1.5, 0.0, 1.5, 0.785]))[2, 3] < 0


def test_executed_topdown_grasp_holds_the_block():
    from acbins.pick.execute import Executor
    from acbins.sim.decompose import convex_pieces
    from acbins.sim.model import mass_properties

    arm, sc = _arm()
    mesh = BOX
    pieces = convex_pieces(mesh, cache_dir=None).pieces
    mass = mass_properties(mesh.volume, mesh.center_mass, mesh.moment_inertia / mesh.density,
                           150.0)
    ex = Executor(pieces, mass, sc)
    rest = ex.settle()
    assert np.allclose(rest[:3, 3], sc.object_pose[:3, 3], atol=0.005)  # a block stays put
    G = topdown_grasp(sc, depth=0.03)
    start = arm.fk(arm_mod.READY)
    e = ex.execute(G, E.pregrasp(G[None])[0], start)
    assert e.outcome == "success", (e.outcome, e.phase)
    # the object ends near the hand at the start pose, not on the table
    assert e.object_final[2, 3] > 0.2
    # a grasp 5 cm beside the block closes on nothing: it does not hold
    miss = G.copy()
    miss[1, 3] += 0.09
    assert ex.execute(miss, E.pregrasp(miss[None])[0], start).outcome == "slip"
