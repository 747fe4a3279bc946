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
