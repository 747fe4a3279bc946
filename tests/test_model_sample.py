"""`acbins.model.sample` and the train / sample commands on a tiny store."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from store_factory import make_store
from typer.testing import CliRunner

from acbins.bins import BinSpec
from acbins.cli.app import app
from acbins.model.sample import choose_bins, load_cloud, load_run, sample_grasps

torch.set_num_threads(1)
SPEC = BinSpec(8, 4)


def test_choose_bins():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(200, 3)) * [0.1, 0.03, 0.01]
    pca = choose_bins(SPEC, pts, "pca", 5)
    both, _ = SPEC.pca_bins(pts)
    assert pca.tolist() == [both[0]] * 3 + [both[1]] * 2
    assert (
        choose_bins(SPEC, pts, "topdown", 2, np.array([0.0, 1.0, 0.0])).tolist()
        == [SPEC.topdown_bin([0.0, 1.0, 0.0])] * 2
    )
    assert choose_bins(SPEC, pts, "2,5", 1).tolist() == [2 * 8 + 5]
    assert 0 <= choose_bins(SPEC, pts, "random", 3, rng=rng)[0] < 32
    with pytest.raises(ValueError, match="--bins"):
        choose_bins(SPEC, pts, "sideways", 1)


def test_load_cloud_formats(tmp_path):
    pts = np.random.default_rng(1).normal(size=(50, 3))
    np.save(tmp_path / "c.npy", pts)
    np.savez(tmp_path / "c.npz", points=pts, other=np.zeros(2))
    import trimesh

    trimesh.PointCloud(pts).export(tmp_path / "c.ply")
    for name in ("c.npy", "c.npz", "c.ply"):
        np.testing.assert_allclose(load_cloud(tmp_path / name), pts, atol=1e-6)


def test_train_then_sample_cli(tmp_path):
    store = make_store(tmp_path / "s.zarr", n_objects=3, n_grasps=20).path
    runner = CliRunner()
    for kind in ("gonet", "evaluator"):
        res = runner.invoke(
            app,
            ["train", str(store), "--model", kind, "--out", str(tmp_path / kind), "--epochs", "1",
             "--batch-size", "4", "--grasps", "8", "--width", "0.0625", "--device", "cpu"],
        )  # fmt: skip
        assert res.exit_code == 0, res.output
        assert "Adam lr 0.0002" in res.output
    cloud = tmp_path / "cloud.npy"
    pts = np.random.default_rng(2).normal(scale=0.05, size=(100, 3))
    np.save(cloud, pts + np.array([0.0, 0.0, 0.7]))
    out = tmp_path / "g.npz"
    res = runner.invoke(
        app,
        ["sample", str(tmp_path / "gonet"), "--cloud", str(cloud), "--bins", "pca", "--n", "10",
         "--evaluator", str(tmp_path / "evaluator"), "--out", str(out)],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    z = np.load(out)
    assert z["poses"].shape == (10, 4, 4) and z["scores"].shape == (10,)
    assert ((z["scores"] >= 0) & (z["scores"] <= 1)).all()
    # translations are back in the camera frame (the cloud sits ~0.7 m away)
    assert abs(z["poses"][:, 2, 3].mean() - 0.7) < 0.5
    run = load_run(tmp_path / "gonet")
    again = sample_grasps(run, np.load(cloud), z["asked"], seed=0)
    np.testing.assert_allclose(again["poses"], z["poses"], atol=1e-6)
