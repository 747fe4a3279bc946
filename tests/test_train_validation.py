"""Validation objects held out of the train split (`acbins.data.training_sets`, `--validation`):
the test split stays unseen by training and by the choice of best.pt."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from model_helpers import TINY
from store_factory import make_store, sphere

from acbins.bins import BinSpec
from acbins.data import training_sets
from acbins.model.cvae import ModelConfig
from acbins.model.heldout import HeldOutSampling
from acbins.model.train import TrainConfig, Trainer, TrainError, read_metrics
from acbins.store.reader import open_store

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    # objects 2, 5, 8, 11 are the test split (store_factory.object_entry): 8 train objects
    return make_store(tmp_path_factory.mktemp("v") / "s.zarr", n_objects=12, n_grasps=12).path


def test_validation_objects_come_from_the_train_split_and_depend_on_seed_only(store):
    st = open_store(store)
    train = np.flatnonzero(st.objects.split == "train")
    a = training_sets(st, 0.25, seed=0)
    assert a.validation_from == "train" and len(a.validation) == 2  # round(0.25 * 8)
    assert set(a.validation) <= set(train) and set(a.train) | set(a.validation) == set(train)
    assert not set(a.train) & set(a.validation)
    assert not set(a.validation) & set(np.flatnonzero(st.objects.split == "test"))
    assert np.array_equal(training_sets(st, 0.25, seed=0).validation, a.validation)
    others = {tuple(training_sets(st, 0.25, seed=s).validation) for s in range(1, 8)}
    assert len(others | {tuple(a.validation)}) > 1  # another seed, other objects


def test_the_choice_follows_the_ids_not_the_store_order():
    from types import SimpleNamespace

    def ids_held(ids: list[str]) -> set[str]:
        objs = SimpleNamespace(id=np.asarray(ids), split=np.asarray(["train"] * len(ids)))
        st = SimpleNamespace(objects=objs, done=np.ones(len(ids), dtype=bool))
        return {ids[i] for i in training_sets(st, 0.3, seed=3).validation.tolist()}

    ids = [f"Mug_{i:032x}_1.0" for i in range(20)]
    assert len(ids_held(ids)) == 6 and ids_held(ids) == ids_held(ids[::-1])


def test_zero_or_too_few_objects_validate_on_the_test_split(store, tmp_path):
    st = open_store(store)
    zero = training_sets(st, 0.0, seed=0)
    assert zero.validation_from == "test"
    assert set(zero.validation) == set(np.flatnonzero(st.objects.split == "test"))
    small = open_store(make_store(tmp_path / "small.zarr", n_objects=3).path)  # 2 train objects
    few = training_sets(small, 0.1, seed=0)
    assert few.validation_from == "test"
    assert few.warning is not None
    assert "validating on the 1 object of the test split" in few.warning
    assert "2 done objects" in few.warning and zero.warning is not None
    assert training_sets(st, 0.25, seed=0).warning is None
    with pytest.raises(ValueError, match="fraction"):
        training_sets(st, 1.0, seed=0)


def _trainer(store: Path, out: Path, resume: bool = False, **kw) -> Trainer:
    cfg = TrainConfig(store=str(store), model="gonet", out=str(out), epochs=1, batch_size=2,
                      grasps=8, lr=1e-3, device="cpu", monitor_views=2, **kw)  # fmt: skip
    mc = ModelConfig("gonet", 8, 4, backbone=TINY)
    return Trainer(cfg, resume=resume, model_config=mc, log=lambda s: None)


def test_trainer_never_reads_the_test_split_and_records_its_sets(store, tmp_path):
    st = open_store(store)
    test = set(np.flatnonzero(st.objects.split == "test").tolist())
    t = _trainer(store, tmp_path / "r", validation=0.25)
    assert not {int(o) for o, _ in t.train_set.items} & test
    assert not {int(o) for o, _ in t.val_set.items} & test
    assert {int(o) for o, _ in t.val_set.items} == set(t.sets.validation.tolist())
    t.fit(max_steps=2)
    rec = next(r for r in read_metrics(tmp_path / "r" / "metrics.jsonl") if r["kind"] == "sets")
    assert rec["validation_from"] == "train" and len(rec["validation_objects"]) == 2
    assert rec["warning"] is None
    assert not set(rec["validation_objects"]) & {str(st.objects.id[i]) for i in test}
    saved = json.loads((tmp_path / "r" / "config.json").read_text())["train"]
    assert saved["validation"] == 0.25
    _trainer(store, tmp_path / "on-test", validation=0.0)  # the record says what it did
    rec = next(r for r in read_metrics(tmp_path / "on-test" / "metrics.jsonl")
               if r["kind"] == "sets")
    assert rec["validation_from"] == "test" and "test split" in rec["warning"]


def test_resume_refuses_another_validation_fraction(store, tmp_path):
    _trainer(store, tmp_path / "r", validation=0.25).fit(max_steps=1)
    with pytest.raises(TrainError, match=r"--validation 0\.25"):
        _trainer(store, tmp_path / "r", resume=True, validation=0.0)
    again = _trainer(store, tmp_path / "r", resume=True, validation=0.25)
    assert again.step == 1


def test_the_sampling_monitor_takes_the_validation_objects(store):
    st = open_store(store)
    held = training_sets(st, 0.25, seed=0).validation
    mon = HeldOutSampling(st, BinSpec(8, 4), views=4, samples=8, objects=held,
                          mesh_lookup=sphere)  # fmt: skip
    assert {i for i, *_ in mon.views} == set(held.tolist())


def test_train_asks_for_its_run_folder(store, tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from acbins.cli.app import app

    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(app, ["train", str(store), "--epochs", "1"])
    assert res.exit_code == 2 and "--out" in res.output
    assert not (tmp_path / "run").exists()  # no silent ./run
