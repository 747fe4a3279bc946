"""`acbins sample RUN --store STORE --object ID --view K`: the cloud of a store's view, gravity
from its camera pose, through the real app."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from store_factory import make_store
from typer.testing import CliRunner

from acbins.bins import BinSpec
from acbins.cli.app import app
from acbins.evaluate.methods import gravity_in_camera
from acbins.store import open_store

torch.set_num_threads(1)
runner = CliRunner()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("sample-store")
    store = make_store(root / "s.zarr", n_objects=3, n_grasps=20, failed=(1,)).path
    res = runner.invoke(app, [
        "train", str(store), "--model", "gonet", "--out", str(root / "gonet"), "--epochs", "1",
        "--batch-size", "4", "--grasps", "8", "--width", "0.0625", "--device", "cpu",
    ])
    assert res.exit_code == 0, res.output
    # a compact epoch line; the full record is in metrics.jsonl
    (epoch,) = [ln for ln in res.output.splitlines() if ln.startswith("epoch 1:")]
    assert len(epoch) < 120 and "val loss" in epoch and "in_bin" in epoch, epoch
    assert "metrics.jsonl" in " ".join(res.output.split())
    return store, root / "gonet"


def test_a_store_view_by_id_samples_in_its_topdown_bin(trained, tmp_path):
    store, run = trained
    st = open_store(store)
    oid = str(st.objects.id[2])
    out = tmp_path / "g.npz"
    res = runner.invoke(app, ["sample", str(run), "--store", str(store), "--object", oid,
                              "--view", "1", "--bins", "topdown", "--n", "6", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert f"object 2 ({oid}) view 1" in " ".join(res.output.split())
    with np.load(out) as z:
        asked = z["asked"]
    v = st.view(2, 1)
    want = BinSpec(8, 4).topdown_bin(gravity_in_camera(v.camera_pose))
    assert asked.tolist() == [int(want)] * 6  # gravity came from the view, not the default


def test_the_same_view_by_index_gives_the_same_samples(trained, tmp_path):
    store, run = trained
    outs = []
    for obj in ("2", str(open_store(store).objects.id[2])):
        out = tmp_path / f"{len(outs)}.npz"
        res = runner.invoke(app, ["sample", str(run), "--store", str(store), "--object", obj,
                                  "--view", "0", "--n", "4", "--out", str(out)])
        assert res.exit_code == 0, res.output
        with np.load(out) as z:
            outs.append(z["grasps7"])
    np.testing.assert_array_equal(outs[0], outs[1])


@pytest.mark.parametrize(
    "args, message",
    [
        ([], "give --cloud FILE or --store STORE"),
        (["--store", "S"], "--store needs --object"),
        (["--store", "S", "--object", "Nope_0"], "no object 'Nope_0'"),
        (["--store", "S", "--object", "1"], "(not written yet, or failed)"),
        (["--store", "S", "--object", "9"], "out of range"),
        (["--store", "S", "--object", "0", "--view", "9"], "view 9 out of range"),
        (["--store", "S", "--object", "0", "--view", "3"], "has no points"),
    ],
)
def test_bad_store_arguments_are_refused_with_a_reason(trained, tmp_path, args, message):
    store, run = trained
    args = [str(store) if a == "S" else a for a in args]
    res = runner.invoke(app, ["sample", str(run), *args, "--out", str(tmp_path / "x.npz")])
    assert res.exit_code == 2, res.output
    assert message in " ".join(res.output.replace("│", " ").split())  # rich's box, unwrapped
    assert not (tmp_path / "x.npz").exists()
