"""Run folders load without running code: the checkpoint format, its version check, and a
crafted pickle refused before it runs."""

from __future__ import annotations

import json
import math
import pickle

import pytest
import torch

from acbins.model import checkpoint
from acbins.model.checkpoint import Checkpoint, CheckpointError
from acbins.model.sample import load_run

META = {
    "model_config": {"kind": "graspnet"}, "bin_spec": {"ny": 8, "np": 4, "name": "y8p4"},
    "store": {"counts": {"points": 64}}, "epoch": 1, "step": 3, "batch_in_epoch": 0,
    "best": math.inf,
}  # fmt: skip


def test_round_trip_keeps_tensors_and_metadata(tmp_path):
    w = {"layer.weight": torch.arange(6.0).reshape(2, 3)}
    rng = {"torch": torch.get_rng_state()}
    path = checkpoint.save(Checkpoint(META, w, {"state": {}, "param_groups": []}, rng),
                           tmp_path / "last.pt")  # fmt: skip
    ck = checkpoint.load(path)
    assert ck.meta == META and math.isinf(ck.meta["best"])
    assert torch.equal(ck.model["layer.weight"], w["layer.weight"])
    assert torch.equal(ck.rng["torch"], rng["torch"])
    assert not list(tmp_path.glob("*.tmp"))


class _Payload:
    """Unpickling this calls ``open(marker, "w")``: what a hostile run folder would do."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_a_crafted_checkpoint_is_refused_without_running_its_code(tmp_path):
    marker = tmp_path / "pwned"
    run = tmp_path / "run"
    run.mkdir()
    torch.save({"format": 2, "meta": json.dumps(META), "model": _Payload(str(marker))},
               run / "best.pt")  # fmt: skip
    assert not marker.exists()
    with pytest.raises(CheckpointError, match="could run code"):
        load_run(run)
    assert not marker.exists(), "loading the checkpoint ran code from it"
    # the same refusal for a plain pickle (not a torch zip) of the payload
    with (run / "best.pt").open("wb") as f:
        pickle.dump({"format": 2, "x": _Payload(str(marker))}, f)
    with pytest.raises(CheckpointError):
        checkpoint.load(run / "best.pt")
    assert not marker.exists()


def test_newer_and_unknown_formats_are_refused_with_the_version(tmp_path):
    path = tmp_path / "c.pt"
    torch.save({"format": checkpoint.FORMAT + 1, "meta": "{}", "model": {}}, path)
    with pytest.raises(CheckpointError, match="newer than this acbins reads"):
        checkpoint.load(path)
    torch.save({"weights": torch.zeros(2)}, path)
    with pytest.raises(CheckpointError, match="no format field"):
        checkpoint.load(path)
    path.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match=r"not a readable checkpoint|could run code"):
        checkpoint.load(path)


def test_format_one_of_plain_values_loads_through_the_safe_path(tmp_path):
    path = tmp_path / "old.pt"
    torch.save({"format": 1, **META, "model": {"w": torch.ones(2)}}, path)
    ck = checkpoint.load(path)
    assert ck.meta["bin_spec"]["name"] == "y8p4" and torch.equal(ck.model["w"], torch.ones(2))


def test_convert_needs_trust_and_writes_the_current_format(tmp_path):
    old, new = tmp_path / "old.pt", tmp_path / "new.pt"
    torch.save({"format": 1, **META, "model": {"w": torch.ones(2)}}, old)
    with pytest.raises(CheckpointError, match="--trust"):
        checkpoint.convert(old, new)
    assert checkpoint.main(["convert", str(old), str(new), "--trust"]) == 0
    raw = torch.load(new, weights_only=True)
    assert raw["format"] == checkpoint.FORMAT
    assert checkpoint.load(new).meta["step"] == 3


def test_weights_copy_drops_the_optimizer_and_rng_and_keeps_the_model(tmp_path):
    w = {"layer.weight": torch.arange(6.0).reshape(2, 3)}
    opt = {"state": {0: {"exp_avg": torch.ones(2, 3)}}, "param_groups": []}
    src = checkpoint.save(Checkpoint(META, w, opt, {"torch": torch.get_rng_state()}),
                          tmp_path / "last.pt")  # fmt: skip
    assert checkpoint.main(["weights", str(src), str(tmp_path / "small.pt")]) == 0
    small = checkpoint.load(tmp_path / "small.pt")
    assert small.meta == META and small.optimizer is None and small.rng is None
    assert torch.equal(small.model["layer.weight"], w["layer.weight"])
    assert (tmp_path / "small.pt").stat().st_size < src.stat().st_size
    assert checkpoint.main(["weights", str(tmp_path / "none.pt"), str(tmp_path / "x.pt")]) == 2
