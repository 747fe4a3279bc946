"""Fault injection, checkpoint outputs: `python -m acbins.model.checkpoint weights|convert IN OUT`
never overwrites a user's file without --overwrite, never writes over a folder or inside a
store, and leaves no temporary file behind."""

from __future__ import annotations

import math

import pytest
import torch
from faults_helpers import tree
from store_factory import make_store

from acbins.model import checkpoint
from acbins.model.checkpoint import Checkpoint

META = {
    "model_config": {"kind": "graspnet"}, "bin_spec": {"ny": 8, "np": 4, "name": "y8p4"},
    "store": {"counts": {"points": 64}}, "epoch": 1, "step": 3, "batch_in_epoch": 0,
    "best": math.inf,
}  # fmt: skip


@pytest.fixture
def last(tmp_path):
    opt = {"state": {0: {"exp_avg": torch.ones(2, 3)}}, "param_groups": []}
    return checkpoint.save(Checkpoint(META, {"w": torch.ones(2, 3)}, opt), tmp_path / "last.pt")


def _old(tmp_path):
    old = tmp_path / "old.pt"
    torch.save({"format": 1, **META, "model": {"w": torch.ones(2)}}, old)
    return old


@pytest.mark.parametrize("command", ["weights", "convert"])
def test_an_existing_file_is_kept_unless_overwrite(tmp_path, last, capsys, command):
    src = last if command == "weights" else _old(tmp_path)
    mine = tmp_path / "thesis.txt"
    mine.write_text("years of work")
    before = tree(tmp_path)
    assert checkpoint.main([command, str(src), str(mine), "--trust"]) == 2
    assert "exists; refusing to overwrite it" in capsys.readouterr().err
    assert tree(tmp_path) == before
    assert checkpoint.main([command, str(src), str(mine), "--trust", "--overwrite"]) == 0
    assert checkpoint.load(mine).meta["step"] == 3  # replaced, on purpose
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_a_store_file_or_a_folder_is_never_written_even_with_overwrite(tmp_path, last, capsys):
    fs = make_store(tmp_path / "s.zarr", n_objects=1)
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "f.txt").write_text("x")
    before = tree(tmp_path)
    for out, says in ((fs.path / "zarr.json", "is inside the zarr store"),
                      (fs.path / "new.pt", "is inside the zarr store"),
                      (tmp_path / "d", "is a folder")):
        for extra in ([], ["--overwrite"]):
            assert checkpoint.main(["weights", str(last), str(out), *extra]) == 2
            err = capsys.readouterr().err
            assert says in err and "Traceback" not in err, err
    assert tree(tmp_path) == before  # the store still opens; no .tmp beside the folder
    import acbins.store as S

    assert S.open_store(fs.path).n_objects == 1


def test_save_over_a_folder_leaves_no_temporary_file(tmp_path, last):
    (tmp_path / "d").mkdir()
    with pytest.raises(checkpoint.CheckpointError, match="is a folder"):
        checkpoint.save(checkpoint.load(last), tmp_path / "d")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "last.pt"]
