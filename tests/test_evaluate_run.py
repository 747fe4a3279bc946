"""`acbins.evaluate.run`, `.report` and `acbins evaluate`: tiny models end to end."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
import typer
from store_factory import RADIUS, make_store
from typer.testing import CliRunner

from acbins import se3
from acbins.bins import BinSpec
from acbins.cli.evaluate import evaluate
from acbins.evaluate import run as R
from acbins.evaluate.report import ORACLE_NOTE, write_report
from acbins.model.cvae import ModelConfig
from acbins.model.pointnet2 import PointNet2Config
from acbins.model.train import TrainConfig, Trainer

torch.set_num_threads(1)
TINY = PointNet2Config(
    sa1=(16, 0.05, 8, (8, 8, 16)), sa2=(8, 0.1, 8, (16, 16, 16)), global_mlp=(16, 32), fc=(32, 32)
)


def sphere(i: int) -> trimesh.Trimesh:
    """Object ``i`` of the store factory: a sphere of RADIUS at its centre (object frame)."""
    m = trimesh.creation.icosphere(subdivisions=2, radius=RADIUS)
    m.apply_translation([0.01 * i, -0.02 * i, 0.05])
    return m


@pytest.fixture(scope="module")
def setup(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("ev")
    fs = make_store(root / "s.zarr", n_objects=6, n_grasps=30, specs=("y8p4", "y4p2"))
    runs = {"store": fs.path}
    kinds = (("g84", "gonet", 8, 4), ("g42", "gonet", 4, 2), ("gn", "graspnet", None, None),
             ("ev", "evaluator", None, None))  # fmt: skip
    for name, kind, ny, np_ in kinds:
        cfg = TrainConfig(
            store=str(fs.path), model=kind, out=str(root / name), ny=ny or 8, np=np_ or 4,
            batch_size=2, grasps=8, device="cpu", hard_negatives=0,
        )  # fmt: skip
        t = Trainer(cfg, model_config=ModelConfig(kind, ny, np_, backbone=TINY), log=lambda s: 0)
        t.fit(max_steps=2)
        runs[name] = root / name
    return runs


def _cfg(setup, **kw) -> R.EvalConfig:
    return R.EvalConfig(
        store=str(setup["store"]), gonet=(str(setup["g84"]), str(setup["g42"])),
        graspnet=str(setup["gn"]), evaluator=str(setup["ev"]),
        views=kw.pop("views", 2), samples=kw.pop("samples", 60), **kw,
    )  # fmt: skip


def test_end_to_end_report_has_every_method_and_metric(setup, tmp_path):
    res = R.run_evaluation(_cfg(setup), mesh_lookup=sphere)
    assert res.objects == ["Can_0002abababababababab_0.03", "Mug_0005abababababababab_0.06"]
    methods = R.method_names(["y8p4", "y4p2"])
    assert res.methods == methods and len(methods) == 2 * 4 * 2 + 1
    assert len(res.trials) == 2 * 2 * len(methods)  # objects x views x methods
    paths = write_report(res, tmp_path / "rep")
    for name in ("report.md", "report.json", "success_coverage.png", "ratio_kept.png",
                 "bin_success.png"):  # fmt: skip
        assert (tmp_path / "rep" / name).stat().st_size > 0
    doc = json.loads(paths["json"].read_text())
    assert set(doc["summary"]) == set(methods)
    for m in methods:
        assert set(R.SCALARS) <= set(doc["summary"][m])
        assert 0.0 <= doc["summary"][m]["ratio_kept"] <= 1.0
        assert np.asarray(doc["bins"][m]["samples"]).shape == (8, 16)
        assert len(doc["curves"][m]["precision"]) == len(R.THRESHOLDS)
    assert doc["summary"]["graspnet"]["ratio_kept"] == 1.0
    assert doc["note"] == ORACLE_NOTE
    md = paths["md"].read_text()
    assert ORACLE_NOTE in md and "gonet[y4p2]/topdown+pca" in md and "99.8%" in md


def test_deterministic_with_the_seed_and_objects_without_mesh_are_skipped(setup):
    a = R.run_evaluation(_cfg(setup, views=1, samples=30), mesh_lookup=sphere)
    b = R.run_evaluation(_cfg(setup, views=1, samples=30), mesh_lookup=sphere)
    assert json.dumps(a.trials) == json.dumps(b.trials)
    c = R.run_evaluation(
        _cfg(setup, views=1, samples=30), mesh_lookup=lambda i: None if i == 2 else sphere(i)
    )
    assert list(c.skipped) == ["Can_0002abababababababab_0.03"] and len(c.objects) == 1
    with pytest.raises(ValueError, match="not a GoNet run"):
        R.run_evaluation(
            R.EvalConfig(str(setup["store"]), (str(setup["gn"]),), str(setup["gn"]), "ev")
        )


def test_gravity_in_camera():
    # a camera above the object looking straight down sees gravity along its +z (forward)
    cam = se3.look_at(np.array([0.0, 0.0, 0.8]), np.zeros(3), np.array([0.0, 1.0, 0.0]))
    np.testing.assert_allclose(R.gravity_in_camera(cam), [0, 0, 1], atol=1e-12)
    # a level camera (looking along object +x, up +z) sees gravity along its +y (down)
    cam = se3.look_at(np.array([-0.8, 0.0, 0.0]), np.zeros(3), np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(R.gravity_in_camera(cam), [0, 1, 0], atol=1e-12)


def test_method_bins_topdown_plus_pca():
    spec = BinSpec(8, 4)
    pts = np.random.default_rng(0).normal(size=(200, 3)) * [0.1, 0.03, 0.01]
    g = np.array([0.0, 1.0, 0.0])
    bins = R.method_bins(spec, pts, "topdown+pca", 9, g, np.random.default_rng(0))
    pca, _ = spec.pca_bins(pts)
    assert bins.tolist() == [spec.topdown_bin(g)] * 3 + [pca[0]] * 3 + [pca[1]] * 3


def test_trial_metrics_hand_made():
    T = np.tile(np.eye(4), (2, 1, 1))
    T[1, :3, 3] = [0.3, 0.0, 0.0]
    samples = np.stack([T[0], T[0], T[1]])
    scores = np.array([0.9, 0.1, 0.5])
    success = np.array([True, False, False])
    kept = np.array([True, True, False])
    row, curve = R.trial_metrics(T, samples, kept, success, scores, np.arange(3), topk=1)
    assert row["coverage"] == 0.5 and row["success"] == 0.5 and row["ratio_kept"] == 2 / 3
    assert row["topk_success"] == 1.0 and not row["failed_trial"]
    assert row["auc"] == pytest.approx(0.0)  # coverage never rises above 0.5
    assert curve["precision"].shape == R.THRESHOLDS.shape
    row, _ = R.trial_metrics(T, samples, np.zeros(3, bool), success, scores, np.arange(3))
    assert row["failed_trial"] and row["success"] == 0.0 and row["auc"] == 0.0
    row, _ = R.trial_metrics(T[:0], samples, kept, success, scores, np.arange(3))
    assert math.isnan(row["coverage"]) and math.isnan(row["auc"])


def test_evaluate_cli(setup, tmp_path, monkeypatch):
    monkeypatch.setattr(R, "find_mesh", lambda store, i: sphere(i))
    app = typer.Typer()
    app.command("evaluate")(evaluate)
    app.command("noop")(lambda: None)  # two commands: typer keeps the command name
    out = tmp_path / "rep"
    res = CliRunner().invoke(
        app,
        ["evaluate", str(setup["store"]), "--gonet", str(setup["g84"]), "--graspnet",
         str(setup["gn"]), "--evaluator", str(setup["ev"]), "--views", "1", "--samples", "20",
         "--out", str(out)],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "oracle" in res.output
    doc = json.loads((out / "report.json").read_text())
    assert doc["config"]["samples"] == 20 and len(doc["objects"]) == 2
