"""`acbins check-labels --judge physics` and the agreement measures it reports."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

from acbins.cli.app import app
from acbins.conventions import FINGERTIP_OFFSET
from acbins.grasps.agreement import Confusion
from acbins.sources.acronym import write_grasp_file

runner = CliRunner()


def test_balanced_accuracy_and_kappa_by_hand():
    c = Confusion(tp=40, fp=10, fn=20, tn=30)
    assert c.specificity == 30 / 40
    assert c.balanced_accuracy == pytest.approx((40 / 60 + 30 / 40) / 2)
    p_o, p_e = 0.7, (50 * 60 + 50 * 40) / 100**2
    assert c.kappa == pytest.approx((p_o - p_e) / (1 - p_e))
    # a constant guess: balanced accuracy one half, kappa zero
    always = Confusion(tp=60, fp=40)
    assert always.balanced_accuracy == 0.5 and always.kappa == 0.0
    assert math.isnan(Confusion().kappa) and math.isnan(Confusion(tp=3).balanced_accuracy)
    d = Confusion(tp=3).as_dict()
    assert d["balanced_accuracy"] is None and d["kappa"] is None
    json.dumps(d)


def _folder(tmp_path):
    root = tmp_path / "src"
    (root / "meshes" / "Box").mkdir(parents=True)
    trimesh.creation.box((0.04, 0.04, 0.04)).export(root / "meshes" / "Box" / "b.obj")
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    held = T.copy()
    held[:3, 3] = [0, 0, FINGERTIP_OFFSET]
    air = T.copy()
    air[:3, 3] = [0, 0, FINGERTIP_OFFSET + 0.3]
    flex = {"object_motion_during_shaking_linear": np.array([0.001, 0.3, 0.002]),
            "object_motion_during_closing_linear": np.array([0.0, 0.1, 0.01])}
    write_grasp_file(root / "grasps" / "Box_b_1.0.h5", np.stack([held, air, held]),
                     np.array([True, False, False]), "meshes/Box/b.obj", 1.0, qualities=flex)
    return root


def test_physics_judge_against_file_labels(tmp_path, monkeypatch):
    monkeypatch.setenv("ACBINS_CACHE", str(tmp_path / "cache"))
    result = runner.invoke(app, ["check-labels", str(_folder(tmp_path)), "--judge", "physics",
                                 "--json"])
    assert result.exit_code == 0, result.output
    d = json.loads(result.stdout)
    assert d["judge"] == "physics"
    o = d["overall"]
    assert (o["tp"], o["fp"], o["fn"], o["tn"]) == (1, 1, 0, 1)  # the 3rd label is "wrong"
    assert o["balanced_accuracy"] == pytest.approx(0.75)
    assert d["reasons"] == {"ok": 3}
    assert d["cost"]["grasps"] == 3 and d["cost"]["steps_per_grasp"] > 0
    m = d["motion"]["object_motion_during_closing_linear"]
    assert m["n"] == 3 and m["spearman"] is not None
    # the grasp in the air never closed on the object: it was not shaken (early exit), so its
    # shaking measure is undefined and left out
    assert d["motion"]["object_motion_during_shaking_linear"]["n"] == 2
    assert d["unknown"] == {"Box_b_1.0": 0}
    assert d["oracle"]["Box_b_1.0"]["tp"] + d["oracle"]["Box_b_1.0"]["fn"] == 1
    assert "object_motion_during_closing_angular" not in d["motion"]  # not in the file


def test_unknown_judge_is_refused(tmp_path):
    result = runner.invoke(app, ["check-labels", str(_folder(tmp_path)), "--judge", "flex"])
    assert result.exit_code == 2


@pytest.mark.slow
def test_physics_judge_on_the_real_mug(acronym_sample):
    # the Acronym mug's first 200 grasps; CoACD runs once (cached in the user's cache)
    result = runner.invoke(app, ["check-labels", str(acronym_sample), "--judge", "physics",
                                 "--max-grasps", "200", "--json"])
    assert result.exit_code == 0, result.output
    o = json.loads(result.stdout)["overall"]
    assert o["n"] == 200
    assert o["balanced_accuracy"] > 0.7  # the oracle: 0.57 on the whole file


def test_unknown_outcomes_are_left_out_and_counted(tmp_path, monkeypatch):
    # the two held grasps blow up at every step (rollout made to return NaN for them): their
    # outcome is unknown, so only the grasp in the air is compared, and the two are counted
    from acbins.sim import protocol

    real = protocol.rollout.rollout

    def broken(model, data, state0, control, **kw):
        state, sensors = real(model, data, state0, control, **kw)
        state = state.copy()
        qpos = protocol._Layout(model).s(protocol.mujoco.mjtState.mjSTATE_QPOS)
        low = state0[:, qpos.start + 2] < 0.2  # the hand's height: the held grasps
        state[low, 5:, qpos.start] = np.nan
        return state, sensors

    monkeypatch.setattr(protocol.rollout, "rollout", broken)
    monkeypatch.setenv("ACBINS_CACHE", str(tmp_path / "cache"))
    result = runner.invoke(app, ["check-labels", str(_folder(tmp_path)), "--judge", "physics",
                                 "--json"])
    assert result.exit_code == 0, result.output
    d = json.loads(result.stdout)
    o = d["overall"]
    assert (o["tp"], o["fp"], o["fn"], o["tn"]) == (0, 0, 0, 1)
    assert d["unknown"] == {"Box_b_1.0": 2}
    assert d["cost"]["reruns"] == 2
    assert sum(v for k, v in d["reasons"].items() if k.startswith("unknown")) == 2
