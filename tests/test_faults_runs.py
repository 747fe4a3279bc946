"""Fault injection, runs: a checkpoint whose position or model configuration was edited out of
range is refused with one sentence (train --resume, sample, evaluate all load through it), and
non-finite hyper-parameters are refused at the CLI before anything starts."""

from __future__ import annotations

import json

import pytest
import torch
from faults_helpers import one_line, run_main, tree
from model_helpers import TINY
from store_factory import make_store

from acbins.model import checkpoint
from acbins.model.checkpoint import CheckpointError
from acbins.model.config import ConfigError, TrainConfig, check_values
from acbins.model.cvae import ModelConfig
from acbins.model.train import Trainer


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("run")
    store = make_store(root / "s.zarr", n_objects=4, n_grasps=12).path
    cfg = TrainConfig(store=str(store), model="gonet", out=str(root / "r"), epochs=1,
                      batch_size=2, grasps=8, lr=1e-3, device="cpu", monitor_views=0,
                      validation=0.0)  # fmt: skip
    torch.set_num_threads(1)
    Trainer(cfg, model_config=ModelConfig("gonet", 8, 4, backbone=TINY),
            log=lambda s: None).fit(max_steps=1)
    return store, root / "r"


def _tampered(run_dir, tmp_path, edit):
    ck = checkpoint.load(run_dir / "last.pt")
    edit(ck.meta)
    out = tmp_path / "r"
    out.mkdir()
    (out / "config.json").write_text((run_dir / "config.json").read_text())
    checkpoint.save(ck, out / "last.pt")
    return out


@pytest.mark.parametrize("edit,says", [
    (lambda m: m.update(epoch=-5), "epoch is -5"),
    (lambda m: m["model_config"].update(ny=int(1e9)), "model_config.ny is 1000000000"),
    (lambda m: m["model_config"].update(ny=1e9), "model_config.ny is 1000000000.0"),
    (lambda m: m["model_config"]["backbone"].update(width=float("nan")), "backbone.width"),
    (lambda m: m["model_config"].update(kind="rm -rf"), "model_config.kind"),
])
def test_a_tampered_checkpoint_is_one_sentence_on_resume(run, tmp_path, capsys, edit, says):
    store, run_dir = run
    out = _tampered(run_dir, tmp_path, edit)
    before = tree(out)
    code, text = run_main(capsys, "train", store, "--out", out, "--model", "gonet",
                          "--resume", "--epochs", "1", "--device", "cpu", "--validation", "0")
    assert code == 2, text
    assert says in text and "damaged or was edited" in text and one_line(text)
    assert tree(out) == before
    with pytest.raises(CheckpointError, match="damaged or was edited"):
        checkpoint.load(out / "last.pt")  # sample and evaluate load through here too


@pytest.mark.parametrize("option,value", [("--lr", "nan"), ("--lr", "inf"), ("--lr", "0"),
                                          ("--kl-weight", "nan"), ("--kl-ramp", "nan")])
def test_non_finite_hyper_parameters_are_refused_at_the_cli(run, tmp_path, capsys, option,
                                                             value):
    store, _ = run
    code, text = run_main(capsys, "train", store, "--out", tmp_path / "new", option, value,
                          "--epochs", "1", "--device", "cpu")
    assert code == 2, text
    assert f"{option}: must be a finite number" in text and one_line(text)
    assert not (tmp_path / "new").exists()


def test_check_values_passes_the_defaults_and_names_the_option():
    check_values(TrainConfig(store="s"))
    with pytest.raises(ConfigError, match=r"--kl-ramp: .* \(got 0\.0\)"):
        check_values(TrainConfig(store="s", kl_ramp=0.0))
    assert json.dumps(TrainConfig(store="s").as_dict())  # still plain data
