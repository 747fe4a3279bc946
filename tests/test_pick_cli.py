"""`acbins pick` end to end, one tiny run per scene: a store of spheres whose meshes its source
folder holds, the committed issue-13 runs (docs/evaluation/issue13/runs), one object, one
orientation, a few samples."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_evaluate_run import make_sourced_store
from typer.testing import CliRunner

from acbins.cli.app import app
from acbins.pick.methods import scene_methods
from acbins.pick.trial import OUTCOMES

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "docs" / "evaluation" / "issue13" / "runs"


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    if not (RUNS / "evaluator" / "last.pt").is_file():
        pytest.skip(f"the committed runs are not here: {RUNS}")
    pytest.importorskip("pybullet_data", reason="the Panda URDF comes with pybullet")
    return make_sourced_store(tmp_path_factory.mktemp("pick"), n_objects=3)


def _args(store: Path, scene: str, out: Path, *extra: str) -> list[str]:
    return ["pick", str(store), "--scene", scene, "--gonet", str(RUNS / "gonet_fb_s0/last.pt"),
            "--graspnet", str(RUNS / "graspnet_s0/last.pt"),
            "--evaluator", str(RUNS / "evaluator/last.pt"), "--objects", "test",
            "--orientations", "1", "--samples", "12", "--top", "2", "--workers", "1",
            "--out", str(out), "--json", *extra]


@pytest.mark.parametrize("scene", ["table", "shelf"])
def test_pick_end_to_end(store, tmp_path, scene, monkeypatch):
    monkeypatch.setenv("ACBINS_CACHE", str(tmp_path / "cache"))
    out = tmp_path / scene
    extra = () if scene == "table" else ("--no-baselines",)
    r = CliRunner().invoke(app, _args(store, scene, out, *extra))
    assert r.exit_code == 0, r.output
    summary = json.loads(r.output)
    assert summary["done"] == 1 and summary["failed"] == []
    doc = json.loads((out / "report.json").read_text())
    methods = scene_methods(scene, scene == "table")
    assert {t["method"] for t in doc["trials"]} == set(methods)
    assert len(doc["trials"]) == len(methods)  # one object, one orientation, one seed each
    for t in doc["trials"]:
        assert t["outcome"] in OUTCOMES
        assert t["success"] == (t["outcome"] == "success")
        assert 0 <= t["kept_env"] <= t["kept_bins"] <= t["samples"] == 12
        if t["method"] == "GN":
            assert t["kept_bins"] == 12  # unconstrained GraspNet keeps every sample
    sc = next(iter(doc["scenes"].values()))[0]
    assert sc["kind"] == scene and len(sc["boxes"]) == (1 if scene == "table" else 5)
    md = (out / "report.md").read_text()
    assert "paper" in md and ("84" in md if scene == "table" else "42" in md)
    assert (out / "claims.md").is_file()
    assert (out / "samples" / "index.json").is_file() and any((out / "scenes").glob("*.npz"))
    # the viewer reads the trials and their samples like an evaluation's
    from acbins.evaluate.samples import open_samples
    from acbins.viz.scene import load_trials

    trials = load_trials(out)
    saved = open_samples(out)
    assert len(trials) == len(methods) and saved.get(trials[0].row) is not None
    _viewer_replays(store, out, trials, saved, 1 if scene == "table" else 5)
    # the same command again resumes: nothing left to do, the same trials
    r2 = CliRunner().invoke(app, _args(store, scene, out, *extra))
    assert r2.exit_code == 0, r2.output
    assert json.loads(r2.output)["skipped"] == 1
    assert json.loads((out / "report.json").read_text())["trials"] == doc["trials"]
    # other settings against the same folder are refused
    r3 = CliRunner().invoke(app, _args(store, scene, out, "--samples", "13"))
    assert r3.exit_code == 2 and "other settings" in r3.output


def _viewer_replays(store: Path, out: Path, trials, saved, n_boxes: int) -> None:
    """`acbins view STORE --evaluation OUT` steps to a pick trial and draws its own cloud and
    its table or shelf beside its samples."""
    import socket

    from acbins.bins import BinSpec
    from acbins.viz.scene import open_pick_scenes
    from acbins.viz.viewer import DatasetViewer, ViewerOptions

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    opts = ViewerOptions(BinSpec(8, 4), trials=trials, trial_samples=saved,
                         trial_scenes=open_pick_scenes(out))
    v = DatasetViewer(store, opts, port=port, log=lambda m: None)
    try:
        v._goto_trial()
        assert v.drawn["trial_cloud"] > 0 and v.drawn["support"] == n_boxes
        assert "drawn" in v.g_trial_counts.content
    finally:
        v.close()


TIMES = ("setup_seconds", "trial_seconds")


@pytest.mark.slow
def test_same_trials_for_any_worker_count(store, tmp_path, monkeypatch):
    monkeypatch.setenv("ACBINS_CACHE", str(tmp_path / "cache"))
    docs = []
    for w in ("1", "2"):
        args = _args(store, "table", tmp_path / f"w{w}", "--no-baselines")
        args[args.index("--objects") + 1] = "all"
        args[args.index("--workers") + 1] = w
        r = CliRunner().invoke(app, args)
        assert r.exit_code == 0, r.output
        doc = json.loads((tmp_path / f"w{w}" / "report.json").read_text())
        docs.append([{k: v for k, v in t.items() if k not in TIMES} for t in doc["trials"]])
    assert len(docs[0]) == 3 * 4  # 3 objects x 4 methods
    assert any(t["executed"] >= 0 for t in docs[0])  # grasps were executed, not only filtered
    assert docs[0] == docs[1]
