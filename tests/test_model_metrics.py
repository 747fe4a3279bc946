"""`acbins.model.metrics` and the CPU preset: in-bin fraction, mean-grasp baselines, heads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from model_helpers import TINY, random_poses
from store_factory import make_store

from acbins import se3
from acbins.bins import BinSpec
from acbins.data import ViewDataset
from acbins.gripper import symmetric_poses
from acbins.model.cvae import GraspCVAE, ModelConfig, build_model
from acbins.model.metrics import (
    HeldOutGrasps,
    chance_in_bin,
    collect_grasps,
    constant_loss,
    cvae_held_out,
    fit_constant_grasps,
    in_bin,
    mean_grasp_baselines,
)
from acbins.model.pointnet2 import PointNet2
from acbins.model.presets import PRESETS, preset_config
from acbins.model.train import Trainer, TrainError, read_metrics

torch.set_num_threads(1)
SPEC = BinSpec(8, 4)


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    return make_store(tmp_path_factory.mktemp("m") / "s.zarr", n_objects=3, n_grasps=20).path


def test_constant_fit_recovers_one_grasp_and_its_flip():
    rng = np.random.default_rng(0)
    g = random_poses(rng, 2)
    # a group of one grasp and its 180-degree roll: the symmetric loss makes them the same
    a = np.concatenate([np.repeat(g[:1], 5, 0), symmetric_poses(np.repeat(g[:1], 5, 0))])
    b = np.repeat(g[1:], 6, 0)
    g7 = torch.from_numpy(se3.pose_to_7(np.concatenate([a, b]))).float()
    groups = torch.tensor([0] * 10 + [1] * 6)
    data = HeldOutGrasps(g7, groups, torch.zeros(16, dtype=torch.long))
    per = fit_constant_grasps(g7, groups, 2)
    assert per.shape == (2, 7)
    assert constant_loss(per, data, by_bin=True) < 2e-3
    one = fit_constant_grasps(g7)
    assert constant_loss(one, data, by_bin=False) > 0.02  # one constant cannot fit both


def test_chance_in_bin_is_the_views_sum_of_squares():
    # view 0: bins 3, 3, 5, 5 (p = 1/2, 1/2 -> 1/2); view 1: bin 7 twice (-> 1)
    data = HeldOutGrasps(
        torch.zeros(6, 7), torch.tensor([3, 3, 5, 5, 7, 7]), torch.tensor([0, 0, 0, 0, 1, 1])
    )
    assert chance_in_bin(data, 32) == pytest.approx((4 * 0.5 + 2 * 1.0) / 6)


def test_in_bin_reads_the_camera_frame_approach():
    T = random_poses(np.random.default_rng(1), 50)
    g7 = torch.from_numpy(se3.pose_to_7(T))
    want = torch.from_numpy(SPEC.flat(SPEC.label_poses(T)))
    assert in_bin(g7, want, SPEC).all()
    assert not in_bin(g7, (want + 1) % SPEC.n_bins, SPEC).any()


def test_head_features_reach_the_output():
    net = PointNet2(0, TINY, copy_features=3, head_features=2)
    xyz = torch.randn(1, 32, 3) * 0.05
    copies = torch.zeros(1, 4, 3)
    head = torch.tensor([[[1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [0.0, 1.0]]])
    out = net(xyz, copies=copies, head=head)
    assert out.shape == (1, 4, net.out_dim)
    torch.testing.assert_close(out[:, 0], out[:, 2])
    assert not torch.allclose(out[:, 0], out[:, 1])  # only the head differs
    with pytest.raises(ValueError, match="head features"):
        net(xyz, copies=copies)


@pytest.mark.parametrize("spec", [SPEC, None])
def test_copies_head_cvae_shapes_gradients_round_trip(spec):
    kind = "gonet" if spec else "graspnet"
    cfg = ModelConfig(kind, 8 if spec else None, 4 if spec else None, backbone=TINY,
                      copies_head=True)  # fmt: skip
    again = ModelConfig.from_dict(cfg.as_dict())
    assert again == cfg
    model = build_model(again)
    assert isinstance(model, GraspCVAE) and model.copies_head
    assert model.decoder.head_features == 4 + (12 if spec else 0)
    xyz = torch.randn(2, 64, 3) * 0.03
    g7 = torch.from_numpy(se3.pose_to_7(random_poses(np.random.default_rng(2), 6))).float()
    labels = torch.randint(0, 4, (2, 3, 2)) if spec else None
    pred, mu, _ = model(xyz, g7.reshape(2, 3, 7), labels)
    assert pred.shape == (2, 3, 7) and mu.shape == (2, 3, 4)
    pred.sum().backward()
    assert all(p.grad is not None for p in model.decoder.parameters())


def test_held_out_metrics_and_baselines(store):
    ds = ViewDataset(store, spec=SPEC, k=8, split="test")
    tr = ViewDataset(store, spec=SPEC, k=8, split="train")
    torch.manual_seed(0)
    model = GraspCVAE(SPEC, backbone=TINY, copies_head=True)
    a = cvae_held_out(model, ds, SPEC, batch_size=2, seed=3)
    b = cvae_held_out(model, ds, SPEC, batch_size=2, seed=3)
    assert a == b  # seeded
    assert 0 <= a["in_bin"] <= 1 and a["recon"] > 0 and a["prior_recon"] > 0
    assert a["grasps"] == len(collect_grasps(ds).g7) > 0
    base = mean_grasp_baselines(collect_grasps(tr), collect_grasps(ds), SPEC.n_bins)
    assert 0 < base["chance_in_bin"] <= 1
    assert 0 < base["mean_grasp"] and 0 < base["bin_mean_grasp"]


def test_presets_and_overrides(store, tmp_path):
    cfg = preset_config("cpu-small", store=str(store), out=str(tmp_path / "r"), lr=None,
                        grasps=4, device="cpu", epochs=1)  # fmt: skip
    assert cfg.lr == PRESETS["cpu-small"].lr and cfg.grasps == 4 and cfg.width == 0.25
    assert preset_config("paper", store="x").lr == 2e-4
    with pytest.raises(TrainError, match="unknown preset"):
        preset_config("gpu-huge", store="x")
    t = Trainer(cfg, log=lambda s: None)
    assert isinstance(t.model, GraspCVAE) and t.model.copies_head
    assert t.model_config.backbone.norm is False and t.model_config.backbone.sa1[0] == 32
    last = t.fit()
    rows = read_metrics(tmp_path / "r" / "metrics.jsonl")
    assert [r["kind"] for r in rows[:2]] == ["sets", "baseline"] and rows[1]["mean_grasp"] > 0
    assert 0 <= last["val_in_bin"] <= 1 and last["val_prior_recon"] > 0


def test_kl_warmup_ramps_in_training_only(store, tmp_path):
    cfg = preset_config("cpu-small", store=str(store), out=str(tmp_path / "w"), device="cpu",
                        kl_weight=0.01, kl_warmup=4, baselines=False)  # fmt: skip
    t = Trainer(cfg, log=lambda s: None)
    t.model.train()
    seen = []
    for step in (0, 2, 4, 9):
        t.step = step
        seen.append(t._kl_weight())
    assert seen == pytest.approx([0.0, 0.005, 0.01, 0.01])
    t.model.eval()
    t.step = 0
    assert t._kl_weight() == 0.01
    kinds = [r["kind"] for r in read_metrics(tmp_path / "w" / "metrics.jsonl")]
    assert kinds == ["sets"]  # baselines=False: no baseline record
