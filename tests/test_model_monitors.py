"""`acbins.model.monitors` and `acbins.model.heldout`: the per-epoch held-out monitors, and
the trainer's KL schedule, point order and best.pt choice."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from model_helpers import TINY
from store_factory import make_store, sphere

from acbins.bins import BinSpec
from acbins.data import ViewDataset
from acbins.model.cvae import GraspCVAE, ModelConfig
from acbins.model.heldout import HeldOutSampling
from acbins.model.monitors import (
    approach_spread_deg,
    bin_spread,
    latent_usage,
    monitor_batch,
    monitor_items,
)
from acbins.model.train import TrainConfig, Trainer, TrainError, read_metrics

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    return make_store(tmp_path_factory.mktemp("m") / "s.zarr", n_objects=6, n_grasps=24).path


def test_monitor_items_take_one_view_per_object_first_and_are_seeded():
    objects = np.repeat(np.arange(4), 5)
    idx = monitor_items(objects, 6, seed=3)
    assert len(set(objects[idx[:4]].tolist())) == 4  # every object before any second view
    assert np.array_equal(idx, monitor_items(objects, 6, seed=3))
    assert not np.array_equal(idx, monitor_items(objects, 6, seed=4))


def test_approach_spread_is_the_mean_angle_to_the_mean_direction():
    R = np.tile(np.eye(3), (2, 1, 1))
    c, s = math.cos(math.radians(20)), math.sin(math.radians(20))
    R[0] = [[1, 0, 0], [0, c, -s], [0, s, c]]  # +z tilted +20 degrees about x
    R[1] = [[1, 0, 0], [0, c, s], [0, -s, c]]  # and -20 degrees
    assert approach_spread_deg(torch.from_numpy(R)) == pytest.approx(20.0)
    assert approach_spread_deg(torch.eye(3).expand(5, 3, 3)) == pytest.approx(0.0, abs=1e-6)


def test_latent_usage_counts_active_units_from_the_posterior_means(store):
    torch.manual_seed(0)
    model = GraspCVAE(BinSpec(8, 4), backbone=TINY).eval()
    batch = monitor_batch(ViewDataset(store, split=None, k=8), 4, seed=0)
    use = latent_usage(model, batch)
    assert len(use["kl_per_dim"]) == 4 and use["kl"] == pytest.approx(sum(use["kl_per_dim"]))
    # a posterior-mean head that ignores its input: no active unit, whatever its KL
    with torch.no_grad():
        model.mu.weight.zero_()
        model.mu.bias.fill_(1.0)
    dead = latent_usage(model, batch)
    assert dead["active_units"] == 0 and dead["kl"] > 4 * 0.5 - 1e-3  # mu = 1: KL >= 0.5/dim
    # a posterior mean that follows the grasp (its translation x 10, in dims 0-2): 3 active
    model.encode = lambda xyz, g7, labels=None: (
        torch.cat([10 * g7[..., :3], torch.zeros_like(g7[..., :1])], -1),
        torch.zeros(*g7.shape[:-1], 4),
    )
    assert latent_usage(model, batch)["active_units"] == 3


def test_bin_spread_is_zero_for_a_decoder_that_ignores_z(store):
    torch.manual_seed(0)
    model = GraspCVAE(BinSpec(8, 4), backbone=TINY).eval()
    batch = monitor_batch(ViewDataset(store, split=None, k=8), 3, seed=0)
    moving = bin_spread(model, batch, n=16, seed=1)
    assert moving == bin_spread(model, batch, n=16, seed=1)  # seeded
    lat = model.latent
    # decode the same z for every sample instead (a collapsed sampler): the spread vanishes
    orig = model.sample

    def same_z(xyz, n, labels=None, generator=None):
        z = torch.zeros(xyz.shape[0], n, lat)
        return model.decode(xyz, z, labels)

    model.sample = same_z
    flat = bin_spread(model, batch, n=16, seed=1)
    model.sample = orig
    assert flat["spread_cm"] == pytest.approx(0.0, abs=1e-4)
    assert flat["spread_deg"] == pytest.approx(0.0, abs=1e-2)
    assert moving["spread_cm"] > flat["spread_cm"]


def test_held_out_sampling_judges_fixed_views_with_the_oracle(store):
    from acbins.store.reader import open_store

    st = open_store(store)
    mon = HeldOutSampling(st, BinSpec(8, 4), views=3, samples=16, seed=0, mesh_lookup=sphere)
    assert len(mon) == 3 and all(st.objects.split[i] == "test" for i, *_ in mon.views)
    torch.manual_seed(0)
    model = GraspCVAE(BinSpec(8, 4), backbone=TINY)
    a, b = mon(model), mon(model)
    assert a == b and a["auc_scores"] == "uniform" and a["views"] == 3
    for k in ("in_bin", "success", "coverage"):
        assert 0.0 <= a[k] <= 1.0
    # without an evaluator the AUC is success x coverage per view, averaged
    assert a["auc"] <= max(a["success"], a["coverage"]) + 1e-12
    none = HeldOutSampling(st, BinSpec(8, 4), views=3, mesh_lookup=lambda i: None)
    assert len(none) == 0


def _cfg(store: Path, out: Path, **kw) -> TrainConfig:
    return TrainConfig(store=str(store), model="gonet", out=str(out), epochs=kw.pop("epochs", 2),
                       batch_size=2, grasps=8, lr=1e-3, device="cpu",
                       monitor_views=kw.pop("monitor_views", 3), monitor_samples=8,
                       **kw)  # fmt: skip


def _trainer(cfg: TrainConfig, **kw) -> Trainer:
    mc = ModelConfig("gonet", 8, 4, backbone=TINY)
    return Trainer(cfg, model_config=mc, log=lambda s: None, **kw)


def test_epochs_log_the_monitors_and_best_is_chosen_by_the_sample_auc(store, tmp_path):
    from acbins.store.reader import open_store

    mon = HeldOutSampling(open_store(store), BinSpec(8, 4), views=2, samples=8,
                          mesh_lookup=sphere)  # fmt: skip
    cfg = _cfg(store, tmp_path / "r", kl_schedule="cyclical", kl_cycle=4, free_bits=0.1, epochs=3)
    t = _trainer(cfg, sample_monitor=mon)
    assert t.select == "sample_auc"
    t.fit()
    rows = [r for r in read_metrics(tmp_path / "r" / "metrics.jsonl") if r["kind"] == "epoch"]
    assert len(rows) == 3
    for r in rows:
        assert len(r["val_kl_per_dim"]) == 4 and 0 <= r["val_active_units"] <= 4
        assert r["val_spread_cm"] >= 0 and r["val_spread_deg"] >= 0
        assert 0 <= r["val_sample_coverage"] <= 1 and r["best_by"] == "sample_auc"
    # best.pt: the highest held-out AUC among the epochs that keep enough in bin, else the
    # highest in-bin ratio
    score = [-r["val_sample_auc"] if r["val_sample_in_bin"] >= 0.9 else 1 - r["val_sample_in_bin"]
             for r in rows]  # fmt: skip
    best = int(np.argmin(score))
    assert [r["is_best"] for r in rows][best] and t.best == pytest.approx(score[best])


def test_auc_selection_needs_the_in_bin_ratio(store, tmp_path):
    t = _trainer(_cfg(store, tmp_path / "r", select="loss"))
    t.cfg = t.cfg.__class__(**{**t.cfg.as_dict(), "select": "sample_auc"})
    good = {"sample_auc": 0.02, "sample_in_bin": 0.95}
    ungated = {"sample_auc": 0.5, "sample_in_bin": 0.3}
    assert t._score(good) == pytest.approx(-0.02)
    assert t._score(ungated) == pytest.approx(0.7) and t._score(ungated) > t._score(good)
    assert t._score({"sample_auc": 0.5, "sample_in_bin": 0.5}) < t._score(ungated)


def test_point_order_shuffle_permutes_the_valid_points_only(store):
    a = ViewDataset(store, split=None, k=8, point_order="stored")
    b = ViewDataset(store, split=None, k=8, point_order="shuffle")
    x, y = a[1], b[1]
    n = int(x["n_points"])
    assert not torch.equal(x["points"][:n], y["points"][:n])
    key = lambda p: np.lexsort(p.numpy().T)  # noqa: E731
    assert np.allclose(x["points"][:n].numpy()[key(x["points"][:n])],
                       y["points"][:n].numpy()[key(y["points"][:n])])  # fmt: skip
    assert torch.equal(y["points"], b[1]["points"])  # seeded by (seed, epoch, object, view)
    with pytest.raises(ValueError, match="point_order"):
        ViewDataset(store, split=None, point_order="sorted")


def test_training_refuses_a_bad_schedule_and_auc_without_a_monitor(store, tmp_path):
    with pytest.raises(TrainError, match="kl-warmup"):
        _trainer(_cfg(store, tmp_path / "a", kl_schedule="warmup"))
    with pytest.raises(TrainError, match="sample monitor"):
        _trainer(_cfg(store, tmp_path / "b", select="sample_auc"))
    assert _trainer(_cfg(store, tmp_path / "c")).select == "loss"


def test_amp_is_a_disabled_autocast_on_the_cpu(store, tmp_path):
    a = _trainer(_cfg(store, tmp_path / "a", epochs=1, monitor_views=0))
    b = _trainer(_cfg(store, tmp_path / "b", epochs=1, monitor_views=0, amp=True))
    assert b.cfg.amp and not b._autocast()._enabled  # asked for, but off on the CPU
    ra, rb = a.fit(max_steps=3), b.fit(max_steps=3)
    assert ra["loss"] == rb["loss"]  # same steps, same numbers: nothing was autocast


def test_bench_train_times_the_amp_path_on_the_cpu():
    import sys

    from conftest import ROOT

    sys.path.insert(0, str(ROOT))
    from benchmarks.bench_train import measure

    assert measure("cpu-small", 1, 2, 1, "cpu", amp=True) > 0


def test_train_cli_takes_the_schedule_options_and_refuses_bad_ones(store, tmp_path):
    from typer.testing import CliRunner

    from acbins.cli.app import app
    base = ["train", str(store), "--preset", "cpu-small", "--device", "cpu", "--epochs", "1"]
    bad = CliRunner().invoke(app, [*base, "--kl-schedule", "warmup", "--kl-warmup", "0",
                                   "--out", str(tmp_path / "a")])  # fmt: skip
    assert bad.exit_code == 2 and "kl-warmup" in bad.output
    ok = CliRunner().invoke(app, [*base, "--kl-schedule", "cyclical", "--kl-cycle", "10",
                                  "--free-bits", "0.2", "--out", str(tmp_path / "b")])  # fmt: skip
    assert ok.exit_code == 0, ok.output
    assert "no held-out mesh reachable" in ok.output  # the factory store has no source folder
    rows = [r for r in read_metrics(tmp_path / "b" / "metrics.jsonl") if r["kind"] == "epoch"]
    assert rows[0]["best_by"] == "loss" and len(rows[0]["val_kl_per_dim"]) == 4
    cfg = __import__("json").loads((tmp_path / "b" / "config.json").read_text())["train"]
    assert cfg["kl_schedule"] == "cyclical" and cfg["free_bits"] == 0.2
