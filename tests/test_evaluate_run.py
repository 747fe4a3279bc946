"""`acbins.evaluate.run`, `.report` and `acbins evaluate`: tiny models end to end."""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import torch
from model_helpers import TINY
from store_factory import labels_from_grasps7, make_store, object_data, object_entry, sphere
from typer.testing import CliRunner

import acbins.store as S
from acbins import se3
from acbins.bins import BinSpec
from acbins.cli.app import app
from acbins.evaluate import aggregate as A
from acbins.evaluate import judges as J
from acbins.evaluate import methods as Mth
from acbins.evaluate import run as R
from acbins.evaluate.report import ORACLE_NOTE, PAPER_ABLATION, ablation, markdown, write_report
from acbins.model.cvae import ModelConfig
from acbins.model.train import TrainConfig, Trainer
from acbins.sources.acronym import write_grasp_file

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def setup(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("ev")
    fs = make_store(root / "s.zarr", n_objects=6, n_grasps=30, specs=("y8p4", "y4p2"))
    runs = {"store": fs.path}
    kinds = (("g84", "gonet", 8, 4), ("g42", "gonet", 4, 2), ("gn", "graspnet", None, None),
             ("ev", "evaluator", None, None))  # fmt: skip
    for name, kind, ny, np_ in kinds:
        cfg = TrainConfig(
            store=str(fs.path), model=kind, out=str(root / name), bins=BinSpec(ny or 8, np_ or 4),
            batch_size=2, grasps=8, device="cpu", hard_negatives=0,
        )  # fmt: skip
        t = Trainer(cfg, model_config=ModelConfig(kind, ny, np_, backbone=TINY), log=lambda s: 0)
        t.fit(max_steps=2)
        runs[name] = root / name
    return runs


def make_sourced_store(root: Path, n_objects: int = 6, missing: tuple[int, ...] = (),
                       object_info: dict | None = None) -> Path:  # fmt: skip
    """A store with the factory's objects whose meshes (:func:`sphere`) are reachable through
    its Acronym-style source folder, as the default mesh lookup of worker processes needs;
    objects in ``missing`` have no grasp file there (unreachable); ``object_info``: the
    ``object/`` group every grasp file gets."""
    src, path = root / "src", root / "sourced.zarr"
    n_views, n_grasps, n_points = 4, 30, 64
    entries, data = [], {}
    for i in range(n_objects):
        d = object_data(i, n_views, n_grasps, n_points, 0, {3} if i == 0 else set())
        mesh_file = f"meshes/Sphere/{i}.obj"
        (src / "meshes" / "Sphere").mkdir(parents=True, exist_ok=True)
        sphere(i).export(src / mesh_file)
        oid, category, _, split, scale = object_entry(i)
        if i not in missing:
            write_grasp_file(src / "grasps" / f"{oid}.h5", d["pose"], d["success"], mesh_file, 1.0,
                             object_info=object_info)  # fmt: skip
        sha = hashlib.sha256((src / mesh_file).read_bytes()).hexdigest()  # Store.mesh checks it
        entries.append((oid, category, sha, split, scale))
        data[i] = d
    settings = {"views": n_views, "grasps": n_grasps, "points": n_points, "seed": 0}
    source = {"path": str(src), "n_files": n_objects - len(missing), "content_sha256": "0" * 64}
    S.create_store(path, settings=settings, objects=entries, source=source)
    for i, d in data.items():
        S.write_object(path, i, S.ObjectData(**d))
    for name in ("y8p4", "y4p2"):
        spec = BinSpec.parse(name)
        S.create_labels(path, spec, {"bins": spec.as_dict()})
        for i, d in data.items():
            S.write_labels(path, spec, i, labels_from_grasps7(d["grasps7"], spec))
    return path


@pytest.fixture(scope="module")
def sourced(tmp_path_factory) -> Path:
    return make_sourced_store(tmp_path_factory.mktemp("src"), missing=(0,))


def _cfg(setup, **kw) -> R.EvalConfig:
    return R.EvalConfig(
        store=str(kw.pop("store", setup["store"])),
        gonet=kw.pop("gonet", (str(setup["g84"]), str(setup["g42"]))),
        graspnet=kw.pop("graspnet", str(setup["gn"])), evaluator=str(setup["ev"]),
        views=kw.pop("views", 2), samples=kw.pop("samples", 60),
        baselines=kw.pop("baselines", False), **kw,
    )  # fmt: skip


def test_end_to_end_report_has_every_method_and_metric(setup, tmp_path):
    res = R.run_evaluation(_cfg(setup), mesh_lookup=sphere)
    assert res.objects == ["Can_0002abababababababab_0.03", "Mug_0005abababababababab_0.06"]
    methods = Mth.method_names(["y8p4", "y4p2"])
    assert res.methods == methods and len(methods) == 2 * 4 * 2 + 1
    assert len(res.trials) == 2 * 2 * len(methods)  # objects x views x methods
    paths = write_report(res, tmp_path / "rep")
    for name in ("report.md", "report.json", "success_coverage.png", "ratio_kept.png",
                 "bin_success.png", "ablation.png"):  # fmt: skip
        assert (tmp_path / "rep" / name).stat().st_size > 0
    doc = json.loads(paths["json"].read_text())
    assert set(doc["summary"]) == set(methods)
    for m in methods:
        assert set(A.SCALARS) <= set(doc["summary"][m])
        assert 0.0 <= doc["summary"][m]["ratio_kept"] <= 1.0
        assert np.asarray(doc["bins"][m]["samples"]).shape == (8, 16)
        assert len(doc["curves"][m]["precision"]) == len(A.THRESHOLDS)
    assert doc["summary"]["graspnet"]["ratio_kept"] == 1.0
    assert doc["note"] == ORACLE_NOTE
    md = paths["md"].read_text()
    assert ORACLE_NOTE in md and "gonet[y4p2]/topdown+pca" in md and "99.8%" in md
    assert "## Resolution ablation" in md
    assert [r["run"] for r in doc["ablation"]["strategies"]["pca"]] == ["y4p2", "y8p4"]
    import matplotlib.image as mpimg

    h, w = mpimg.imread(tmp_path / "rep" / "success_coverage.png").shape[:2]
    assert w / h < 4, (w, h)  # two GoNet runs: one row of two panels, legends beside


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
    np.testing.assert_allclose(Mth.gravity_in_camera(cam), [0, 0, 1], atol=1e-12)
    # a level camera (looking along object +x, up +z) sees gravity along its +y (down)
    cam = se3.look_at(np.array([-0.8, 0.0, 0.0]), np.zeros(3), np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(Mth.gravity_in_camera(cam), [0, 1, 0], atol=1e-12)


def test_method_bins_topdown_plus_pca():
    spec = BinSpec(8, 4)
    pts = np.random.default_rng(0).normal(size=(200, 3)) * [0.1, 0.03, 0.01]
    g = np.array([0.0, 1.0, 0.0])
    bins = Mth.method_bins(spec, pts, "topdown+pca", 9, g, np.random.default_rng(0))
    pca, _ = spec.pca_bins(pts)
    assert bins.tolist() == [spec.topdown_bin(g)] * 3 + [pca[0]] * 3 + [pca[1]] * 3


def test_trial_metrics_hand_made():
    T = np.tile(np.eye(4), (2, 1, 1))
    T[1, :3, 3] = [0.3, 0.0, 0.0]
    samples = np.stack([T[0], T[0], T[1]])
    scores = np.array([0.9, 0.1, 0.5])
    success = np.array([True, False, False])
    kept = np.array([True, True, False])
    row, curve = A.trial_metrics(T, samples, kept, success, scores, np.arange(3), topk=1)
    assert row["coverage"] == 0.5 and row["success"] == 0.5 and row["ratio_kept"] == 2 / 3
    assert row["topk_success"] == 1.0 and not row["failed_trial"]
    assert row["auc"] == pytest.approx(0.0)  # coverage never rises above 0.5
    assert curve["precision"].shape == A.THRESHOLDS.shape
    row, _ = A.trial_metrics(T, samples, np.zeros(3, bool), success, scores, np.arange(3))
    assert row["failed_trial"] and row["success"] == 0.0 and row["auc"] == 0.0
    row, _ = A.trial_metrics(T[:0], samples, kept, success, scores, np.arange(3))
    assert math.isnan(row["coverage"]) and math.isnan(row["auc"])


def test_evaluate_cli(setup, tmp_path, monkeypatch):
    monkeypatch.setattr(S.Store, "mesh", lambda store, i: sphere(i))
    out = tmp_path / "rep"
    res = CliRunner().invoke(
        app,
        ["evaluate", str(setup["store"]), "--gonet", str(setup["g84"]), "--graspnet",
         str(setup["gn"]), "--evaluator", str(setup["ev"]), "--views", "1", "--samples", "20",
         "--out", str(out), "--save-samples", "--refine-steps", "1"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "oracle" in res.output
    assert "gonet[y8p4]/pca" in res.output  # method names printed as they are, not as markup
    doc = json.loads((out / "report.json").read_text())
    assert doc["config"]["samples"] == 20 and len(doc["objects"]) == 2
    from acbins.evaluate.samples import open_samples

    saved = open_samples(out)  # --save-samples wrote every trial's samples beside the report
    assert saved is not None and len(saved) == len(doc["trials"])
    assert sorted(p.name for p in (out / "samples").iterdir()) == [
        "index.json", "object_00002.npz", "object_00005.npz"]  # fmt: skip
    rows = {r["method"]: k for k, r in enumerate(doc["trials"])}  # each method's last: one view
    refined = saved.get(rows["gonet[y8p4]/pca+refine"])  # refined rows keep their asked bins
    assert refined.method == "gonet[y8p4]/pca+refine" and (refined.asked >= 0).all()
    assert set(refined.asked.tolist()) == set(doc["trials"][rows["gonet[y8p4]/pca"]]["asked"])


# --- parallel over objects --------------------------------------------------------------------
def _same(a: R.EvalResult, b: R.EvalResult) -> None:
    for key in ("objects", "skipped", "trials", "summary", "per_object", "curves", "bins"):
        # json: NaN == NaN, and every float compared bit for bit through repr
        assert json.dumps(getattr(a, key)) == json.dumps(getattr(b, key)), key


def _same_samples(a: R.EvalResult, b: R.EvalResult) -> None:
    assert [o for o, _ in a.samples] == [o for o, _ in b.samples]
    for (_, ta), (_, tb) in zip(a.samples, b.samples, strict=True):
        assert len(ta) == len(tb)
        for x, y in zip(ta, tb, strict=True):
            assert (x.method, x.index, x.view, x.trial) == (y.method, y.index, y.view, y.trial)
            for k in ("poses", "kept", "success", "scores", "asked", "asked_bins"):
                np.testing.assert_array_equal(getattr(x, k), getattr(y, k), err_msg=k)


# 7-11 s on one busy core: each spawned worker imports torch and loads the runs
@pytest.mark.slow
def test_two_workers_give_the_one_worker_result(setup, sourced):
    one = R.run_evaluation(
        _cfg(setup, store=sourced, objects="all", views=1, samples=30, save_samples=True)
    )
    seen = []
    two = R.run_evaluation(
        _cfg(setup, store=sourced, objects="all", views=1, samples=30, workers=2,
             save_samples=True),
        progress=lambda done, total, oid: seen.append((done, total, oid)),
    )  # fmt: skip
    _same_samples(one, two)  # the saved samples too, merged in object order
    assert sum(len(t) for _, t in two.samples) == len(two.trials)
    # object 0's grasp file is missing: skipped by the default lookup in both paths
    assert list(one.skipped) == ["Mug_0000abababababababab_0.01"] and len(one.objects) == 5
    assert len(one.trials) == 5 * len(one.methods)
    _same(one, two)
    assert [d for d, _, _ in seen] == [1, 2, 3, 4, 5, 6] and {t for _, t, _ in seen} == {6}
    assert sorted(o for _, _, o in seen) == sorted([*one.objects, *one.skipped])
    assert two.config["workers"] == 2 and one.config["workers"] == 1


def test_a_custom_mesh_lookup_needs_one_worker(setup):
    with pytest.raises(ValueError, match=r"mesh_lookup.*workers=1"):
        R.run_evaluation(_cfg(setup, workers=2), mesh_lookup=sphere)


def test_resolve_workers():
    assert R.resolve_workers(1, 5) == 1 and R.resolve_workers(4, 2) == 2
    assert R.resolve_workers(3, 0) == 1  # nothing to do still needs no pool
    assert R.resolve_workers(0, 100) == min(100, len(os.sched_getaffinity(0)))
    with pytest.raises(ValueError, match="workers"):
        R.resolve_workers(-1, 3)


def test_evaluate_cli_workers_and_ablation(tmp_path, monkeypatch):
    # the real spawn path is test_two_workers_give_the_one_worker_result's; here: the option
    # reaches the config, and the CLI writes the ablation plot of a two-run result
    seen = []

    def fake(cfg, **kw):
        seen.append(cfg)
        return _hand_result(["y8p4", "y4p2"])

    monkeypatch.setattr(R, "run_evaluation", fake)
    out = tmp_path / "rep"
    args = ["evaluate", "s.zarr", "--gonet", "a", "--gonet", "b", "--graspnet", "g",
            "--evaluator", "e", "--out", str(out)]  # fmt: skip
    res = CliRunner().invoke(app, [*args, "--workers", "0"])
    assert res.exit_code == 0, res.output
    assert seen[-1].workers == 0 and seen[-1].gonet == ("a", "b")
    assert (out / "ablation.png").stat().st_size > 0
    assert "## Resolution ablation" in (out / "report.md").read_text()
    assert CliRunner().invoke(app, args).exit_code == 0 and seen[-1].workers == 1  # default
    assert CliRunner().invoke(app, [*args, "--workers", "-1"]).exit_code == 2
    assert not seen[-1].save_samples  # off by default
    assert CliRunner().invoke(app, [*args, "--save-samples"]).exit_code == 0
    assert seen[-1].save_samples


# --- resolution ablation ----------------------------------------------------------------------
def _hand_result(labels: list[str]) -> R.EvalResult:
    """An EvalResult made by hand: GoNet run ``k`` keeps ``0.9 - 0.1 k`` and succeeds at
    ``0.5 + 0.1 k`` with PCA bins, half that with random bins."""
    methods = Mth.method_names(labels)
    summary = {m: {k: 0.25 for k in A.SCALARS} | {"trials": 4, "objects": 2} for m in methods}
    for k, lab in enumerate(labels):
        for strategy, f in (("pca", 1.0), ("random", 0.5)):
            summary[f"gonet[{lab}]/{strategy}"].update(
                ratio_kept=f * (0.9 - 0.1 * k), success=f * (0.5 + 0.1 * k), auc=0.125 * f
            )
    zeros = np.zeros((8, 16), dtype=int).tolist()
    k = len(A.THRESHOLDS)
    curve = {"threshold": A.THRESHOLDS.tolist(), "precision": [0.5] * k, "coverage": [0.25] * k}
    cfg = dict(store="s.zarr", objects="test", views=1, samples=10, topk=1, topk_samples=10,
               seed=0, max_distance=0.02, max_angle_deg=10.0)  # fmt: skip
    return R.EvalResult(
        config=cfg,
        runs={"gonet": {lab: f"runs/{lab}" for lab in labels}, "graspnet": "gn", "evaluator": "ev"},
        methods=methods,
        summary=summary,
        bins={m: {"samples": zeros, "successes": zeros} for m in methods},
        curves={m: curve for m in methods},
    )


def test_ablation_section_iff_two_gonet_runs(tmp_path):
    one = _hand_result(["y8p4"])
    assert ablation(one) is None and "## Resolution ablation" not in markdown(one)
    res = _hand_result(["y8p4", "y4p2", "y8p4#2"])
    abl = ablation(res)
    assert abl is not None and list(abl["strategies"]) == ["pca", "random"]
    pca = abl["strategies"]["pca"]
    # sorted by (yaw, pitch) bins; a second run of one resolution keeps its place
    assert [(r["run"], r["bins"], r["in_paper"]) for r in pca] == [
        ("y4p2", 8, True), ("y8p4", 32, True), ("y8p4#2", 32, True)
    ]  # fmt: skip
    assert pca[0]["success"] == pytest.approx(0.6) and pca[0]["ratio_kept"] == pytest.approx(0.8)
    assert abl["strategies"]["random"][1]["success"] == pytest.approx(0.25)
    md = markdown(res)
    assert md.count("## Resolution ablation") == 1 and PAPER_ABLATION in md
    assert "16/8" in md and "high pitch resolutions did worse" in md
    section = md.split("## Resolution ablation")[1].split("\n## ")[0]
    assert "| `y4p2` | 4 x 2 | 8 | yes | 80.0% | 60.0% | 25.0% | 0.125 | 25.0% |" in section
    assert "| `y4p2` | 4 x 2 | 8 | yes | 40.0% | 30.0% | 25.0% | 0.062 | 25.0% |" in section
    paths = write_report(res, tmp_path / "rep")
    assert paths["ablation"].name == "ablation.png" and paths["ablation"].stat().st_size > 0
    doc = json.loads(paths["json"].read_text())
    assert doc["ablation"]["strategies"]["pca"][0]["run"] == "y4p2"
    assert doc["ablation"]["paper"]["finding"] == PAPER_ABLATION
    paths = write_report(one, tmp_path / "one")
    assert "ablation" not in paths and not (tmp_path / "one" / "ablation.png").exists()
    assert json.loads(paths["json"].read_text())["ablation"] is None


# --- saved samples (--save-samples) -----------------------------------------------------------
def test_saved_samples_round_trip_and_leave_the_numbers_alone(setup, tmp_path):
    from acbins.evaluate.samples import open_samples
    from acbins.viz.scene import trial_drawing

    plain = R.run_evaluation(_cfg(setup, views=1, samples=30), mesh_lookup=sphere)
    saved = R.run_evaluation(
        _cfg(setup, views=1, samples=30, save_samples=True), mesh_lookup=sphere
    )
    _same(plain, saved)  # identical numbers with and without the option
    assert plain.samples == [] and not (tmp_path / "plain" / "samples").exists()
    write_report(plain, tmp_path / "plain")
    assert open_samples(tmp_path / "plain") is None  # a report without samples says so
    paths = write_report(saved, tmp_path / "rep")
    doc = json.loads(paths["json"].read_text())
    assert doc["config"]["save_samples"] is True and "samples" not in doc
    got = open_samples(paths["json"])
    assert got is not None and len(got) == len(doc["trials"]) == len(saved.trials)
    memory = [t for _, ts in saved.samples for t in ts]
    assert [t.trial for t in memory] == list(range(len(doc["trials"])))
    specs = {"y8p4": BinSpec(8, 4), "y4p2": BinSpec(4, 2)}
    for row, tr in enumerate(doc["trials"]):
        t = got.get(row)
        assert (t.method, t.index, t.view, t.trial) == (tr["method"], tr["index"], tr["view"], row)
        assert t.poses.shape == (30, 4, 4) and t.poses.dtype == np.float32
        for k in ("poses", "kept", "success", "scores", "asked", "asked_bins"):
            np.testing.assert_array_equal(getattr(t, k), getattr(memory[row], k), err_msg=k)
        assert int(t.kept.sum()) == tr["kept"] and t.asked_bins.tolist() == tr["asked"]
        assert np.array_equal(t.success == -1, ~t.kept)  # judged exactly where kept
        if t.kept.any():
            assert np.mean(t.success[t.kept]) == pytest.approx(tr["success"])
        assert np.isfinite(t.scores[t.kept]).all()
        # what the viewer draws of it: the report's kept and success, rejected the rest
        counts = trial_drawing(t.poses, t.kept, t.success).counts
        assert counts[2] == tr["samples"] - tr["kept"] and counts[:2].sum() == tr["kept"]
        if tr["kept"]:
            assert counts[0] / tr["kept"] == pytest.approx(tr["success"])
        if "/" in tr["method"] and not tr["method"].startswith("graspnet"):
            # one asked bin per sample; kept when the sample lands there
            spec = specs[tr["method"].split("[", 1)[1][:4]]
            assert (t.asked >= 0).all() and set(np.unique(t.asked)) == set(tr["asked"])
            reached = spec.flat(spec.label_poses(t.poses.astype(np.float64)))
            assert np.array_equal(reached == t.asked, t.kept)
        else:
            assert (t.asked == -1).all()
    assert got.get(len(doc["trials"])) is None


def test_saved_samples_refuse_other_files(tmp_path):
    from acbins.errors import SourceError
    from acbins.evaluate import samples as SS

    t = SS.TrialSamples.of("graspnet", 3, 1, np.tile(np.eye(4), (4, 1, 1)),
                           [1, 0, 1, 1], [1, 1, 0, 1], np.zeros(4), [])  # fmt: skip
    t.trial = 7
    index = SS.write_samples(tmp_path, [("obj", [t])])
    back = SS.open_samples(tmp_path).get(7)
    assert back.success.tolist() == [1, -1, 0, 1] and back.asked.tolist() == [-1] * 4
    doc = json.loads(index.read_text())
    index.write_text(json.dumps({**doc, "version": SS.VERSION + 1}))
    with pytest.raises(SourceError, match=r"index\.json: version 2 is newer"):
        SS.open_samples(tmp_path)
    index.write_text(json.dumps({**doc, "format": "other"}))
    with pytest.raises(SourceError, match="format 'other'"):
        SS.open_samples(tmp_path / "report.json")
    index.write_text(json.dumps(doc))
    (tmp_path / "samples" / "object_00003.npz").write_text("not a zip")
    with pytest.raises(SourceError, match=r"object_00003\.npz: cannot read"):
        SS.open_samples(tmp_path).get(7)


def _by_run(res: R.EvalResult) -> dict[tuple, dict[str, float]]:
    """Every trial keyed by what it measured: the run behind it (its checkpoint), the
    resolution and strategy, the object and view; labels like ``y8p4#2`` say where a run was
    listed, so they are not part of the key."""
    ids = res.runs["ids"]
    out = {}
    for t in res.trials:
        m = t["method"]
        head, _, rest = m.partition("[")
        lab, _, strategy = rest.partition("]")
        if head == "gonet":
            who = ids["gonet"][lab]["checkpoint"]
        elif head.startswith("graspnet"):
            who = ids["graspnet"][head]["checkpoint"]
        else:
            who = head  # a baseline: learns nothing
        res_name = lab.split("#", 1)[0]
        key = (who, head.split("#")[0], res_name, strategy, t["object"], t["view"])
        assert key not in out, f"{key} measured twice (a run counted more than once)"
        out[key] = {k: t[k] for k in A.SCALARS if k != "topk_success_physics"}
    return out


def _assert_same_numbers(a: dict, b: dict) -> None:
    for key, row in b.items():
        for k, x in row.items():
            y = a[key][k]
            assert (math.isnan(x) and math.isnan(y)) or x == pytest.approx(y, abs=1e-9), (key, k)


def test_numbers_do_not_depend_on_the_order_or_subset_of_runs(setup, tmp_path):
    gn2 = tmp_path / "gn2"  # a second GraspNet training seed
    cfg = TrainConfig(store=str(setup["store"]), model="graspnet", out=str(gn2), seed=1,
                      batch_size=2, grasps=8, device="cpu", hard_negatives=0)  # fmt: skip
    mc = ModelConfig("graspnet", None, None, backbone=TINY)
    Trainer(cfg, model_config=mc, log=lambda s: 0).fit(max_steps=2)
    g84, g42, gn = (str(setup[k]) for k in ("g84", "g42", "gn"))
    kw = dict(views=1, samples=30, baselines=True, strategies=("pca", "random"))
    run = lambda **c: R.run_evaluation(_cfg(setup, **kw, **c), mesh_lookup=sphere)  # noqa: E731
    a = run(gonet=(g84, g42), graspnet=gn, graspnet_seeds=(str(gn2),))
    b = run(gonet=(g42, g84), graspnet=str(gn2), graspnet_seeds=(gn,))
    c = run(gonet=(g84,), graspnet=str(gn2))
    ka, kb, kc = _by_run(a), _by_run(b), _by_run(c)
    assert set(ka) == set(kb) and len(ka) == len(a.trials)
    _assert_same_numbers(ka, kb)  # another order: the same numbers, run by run
    assert set(kc) < set(ka)
    _assert_same_numbers(ka, kc)  # a subset: its runs' numbers unchanged
    # each GraspNet run is filtered once per resolution, not once per GoNet run
    assert sum(m.startswith("graspnet[") for m in a.methods) == 2 * 2  # resolutions x strategies
    # the report records what pairs runs across models: their training seeds
    assert {v["train_seed"] for v in a.runs["ids"]["graspnet"].values()} == {0, 1}
    assert a.runs["ids"]["gonet"]["y8p4"]["run_id"] == b.runs["ids"]["gonet"]["y8p4"]["run_id"]


def test_figure_grids_fill_rows_of_three_and_hide_the_rest():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from acbins.evaluate.report import _grid

    for n, shape in ((1, (1, 1)), (2, (1, 2)), (3, (1, 3)), (4, (2, 3)), (7, (3, 3))):
        fig, axes = _grid(plt, n, 4.0, 3.0)
        assert len(axes) == n and all(ax.get_visible() for ax in axes)
        grid = fig.axes
        assert len(grid) == shape[0] * shape[1]
        assert sum(not ax.get_visible() for ax in grid) == shape[0] * shape[1] - n
        w, h = fig.get_size_inches()
        assert (w, h) == (4.0 * shape[1], 3.0 * shape[0])  # never a strip wider than 3 panels
        plt.close(fig)


def test_the_store_finds_each_objects_source_file_and_checked_mesh(tmp_path):
    path = make_sourced_store(tmp_path, n_objects=3, missing=(0,))
    st = S.open(path)
    assert st.source_file(0) is None and st.mesh(0) is None  # no grasp file of object 0
    assert st.source_file(1).name == f"{st.objects.id[1]}.h5"
    np.testing.assert_allclose(st.mesh(1).vertices, sphere(1).vertices, atol=1e-6)
    obj = tmp_path / "src" / "meshes" / "Sphere" / "2.obj"
    obj.write_text(obj.read_text() + "\n# edited\n")  # another file than the one rendered
    assert S.open(path).mesh(2) is None


def test_heldout_kind_is_categories_only_when_no_test_category_was_trained_on():
    from types import SimpleNamespace

    def store(cats, splits):
        return SimpleNamespace(objects=SimpleNamespace(category=np.array(cats),
                                                       split=np.array(splits)))  # fmt: skip

    by_object = store(["Mug", "Mug", "Can", "Can"], ["train", "test", "train", "test"])
    assert R.heldout_kind(by_object, [1, 3]) == "objects"
    by_category = store(["Mug", "Mug", "Can", "Can"], ["train", "train", "test", "test"])
    assert R.heldout_kind(by_category, [2, 3]) == "categories"


def test_the_physics_judge_gets_each_objects_grasp_file_properties(setup, tmp_path, monkeypatch):
    """`evaluate --judge physics` simulates with the mass and friction the object's grasp file
    gives, as `synth --judge physics` labelled with and the hard negatives are judged with."""
    info = {"mass": 0.123, "com": np.zeros(3), "inertia": np.eye(3) * 1e-5, "density": 150.0,
            "friction": 0.7}  # fmt: skip
    store = make_sourced_store(tmp_path, n_objects=3, object_info=info)
    seen: list = []

    def fake():
        def judge(mesh, poses, object_info):
            seen.append(object_info)
            return np.ones(len(poses), bool)

        return judge

    monkeypatch.setattr(J, "physics_function", fake)
    R.run_evaluation(_cfg(setup, store=store, objects="all", views=1, samples=8,
                          judge="physics"))  # fmt: skip
    assert seen, "the physics judge was never called"
    for got in seen:
        assert got is not None and got["mass"] == pytest.approx(0.123)
        assert got["friction"] == pytest.approx(0.7)
