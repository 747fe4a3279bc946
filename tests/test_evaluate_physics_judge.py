"""`acbins evaluate --judge physics|both` runs the real MuJoCo judge (acbins.sim), one scene per
object, on grasps whose answer is known."""

from __future__ import annotations

import numpy as np
import trimesh
from test_sim import top_down

from acbins.evaluate import judges as J


def test_the_physics_judge_of_evaluate_holds_a_box_and_drops_air(monkeypatch, tmp_path):
    monkeypatch.setenv("ACBINS_CACHE", str(tmp_path))
    box = trimesh.creation.box((0.04, 0.04, 0.04))
    poses = np.stack([top_down((0, 0, 0.0)), top_down((0, 0, 0.2))])
    physics = J.make_judges("physics", box)
    assert physics.topk is None
    assert physics.primary(poses).tolist() == [True, False]
    both = J.make_judges("both", box)
    assert both.primary(poses).tolist()[1] is False  # the oracle: no contact in the air
    assert both.topk(poses).tolist() == [True, False]
    assert both.topk(np.zeros((0, 4, 4))).shape == (0,)


def test_the_physics_judge_of_evaluate_simulates_with_the_files_mass(monkeypatch, tmp_path):
    """The grasp file's ``object/`` group decides what is simulated: a 4 cm box the fingers
    hold at its own mass (150 kg/m^3, ~10 g) slips out once the file says it weighs 100 kg
    (981 N against at most 2 x 70 N of friction)."""
    monkeypatch.setenv("ACBINS_CACHE", str(tmp_path))
    box = trimesh.creation.box((0.04, 0.04, 0.04))
    pose = top_down((0, 0, 0.0))[None]
    heavy = {"mass": 100.0, "com": np.zeros(3), "inertia": np.eye(3) * 100.0 * 0.04**2 / 6}
    assert J.make_judges("physics", box).primary(pose).tolist() == [True]
    assert J.make_judges("physics", box, object_info=heavy).primary(pose).tolist() == [False]
