"""`acbins evaluate --judge-subset N`: the judge decides the first N kept samples of each trial
(draw order) and its top-k; the metrics that need success come from those, stated."""

from __future__ import annotations

import math

import numpy as np
import pytest
from store_factory import sphere
from test_evaluate_budget import _poses, _toy
from test_evaluate_run import _assert_same_numbers, _by_run, _cfg, setup, sourced  # noqa: F401
from typer.testing import CliRunner

from acbins.cli.app import app
from acbins.evaluate import aggregate as A
from acbins.evaluate import budget as Bu
from acbins.evaluate import judges as J
from acbins.evaluate import run as R
from acbins.evaluate.report import judge_note, markdown
from acbins.evaluate.subset import judged_prefix, judged_subset


def test_the_subset_is_the_first_n_kept_in_draw_order():
    kept = np.array([False, True, True, False, True, True])
    assert judged_subset(kept, 2).tolist() == [False, True, True, False, False, False]
    rev = np.arange(6)[::-1]
    assert judged_subset(kept, 2, rev).tolist() == [False, False, False, False, True, True]
    assert judged_subset(kept, None).tolist() == kept.tolist()
    assert judged_subset(kept, 10).tolist() == kept.tolist()  # N >= kept: every kept one
    with pytest.raises(ValueError, match="at least 1"):
        judged_subset(kept, 0)
    assert judged_prefix(kept, judged_subset(kept, 2)) == 4  # draw 4: the first unjudged kept
    assert judged_prefix(kept, kept) == 6


def test_toy_budget_with_a_judged_subset_has_its_known_numbers():
    # 10 targets; every 4th draw kept, landing on target j // 4; even targets succeed
    targets, samples, kept, success = _toy()
    judged = judged_subset(kept, 3)  # kept draws 0, 4, 8: targets 0, 1, 2 (two succeed)
    rec = Bu.trial_budget(targets, samples, kept, success, draw_budgets=(1, 8, 12, 13, 40),
                          kept_budgets=(1, 3, 4, 10), judged=judged)  # fmt: skip
    c = rec["curves"]
    assert rec["judged"] == 3 and rec["successes"] == 2 and rec["kept"] == 10
    # success-coverage: measured while every kept draw so far was judged (12 draws, 3 kept)
    assert c["success_coverage_kept"][:2] == pytest.approx([0.1, 0.2])
    assert all(math.isnan(x) for x in c["success_coverage_kept"][2:])
    assert c["success_coverage_draws"][:3] == pytest.approx([0.1, 0.1, 0.2])  # 1, 8, 12
    assert all(math.isnan(x) for x in c["success_coverage_draws"][3:])
    # coverage needs no judge: unchanged
    full = Bu.trial_budget(targets, samples, kept, success, draw_budgets=(1, 8, 12, 13, 40),
                           kept_budgets=(1, 3, 4, 10))  # fmt: skip
    assert c["coverage_draws"] == full["curves"]["coverage_draws"]
    assert c["coverage_kept"] == full["curves"]["coverage_kept"]
    # success yield: 1/4 kept per draw x 2/3 of the judged succeed (full judging: 5/40)
    assert rec["success_yield"] == pytest.approx(0.25 * 2 / 3)
    assert full["success_yield"] == pytest.approx(5 / 40)
    same = Bu.trial_budget(targets, samples, kept, success, judged=judged_subset(kept, 10))
    assert _same_budget(same, Bu.trial_budget(targets, samples, kept, success))


def test_toy_trial_metrics_with_a_judged_subset():
    targets = _poses(np.array([0.0, 0.3]))
    samples = _poses(np.array([0.0, 0.6, 0.3, 0.9]))  # 0 covers target 0, 2 covers target 1
    scores = np.array([0.9, 0.8, 0.7, 0.6])
    success = np.array([True, False, True, True])
    kept = np.ones(4, dtype=bool)
    judged = np.array([True, True, False, False])
    row, _ = A.trial_metrics(targets, samples, kept, success, scores, np.arange(4), topk=1,
                             judged=judged)  # fmt: skip
    assert row["success"] == 0.5 and row["judged"] == 2 and row["topk_success"] == 1.0
    assert row["coverage"] == 1.0  # every kept sample covers, judged or not
    # precision of the judged above each threshold: 1, 1/2, 1/2, 1/2 against coverage
    # 0.5, 0.5, 1, 1: area 0.5 x 0.5 (full judging: 1, 1/2, 2/3, 3/4: 0.5 x (1/2 + 2/3) / 2)
    assert row["auc"] == pytest.approx(0.25)
    full, _ = A.trial_metrics(targets, samples, kept, success, scores, np.arange(4), topk=1)
    assert full["auc"] == pytest.approx(0.5 * (0.5 + 2 / 3) / 2) and full["success"] == 0.75


class _Counting:
    """A deterministic stand-in for the physics judge (per grasp: above the plane z = 0.55 in
    the object frame), counting what it judges."""

    def __init__(self) -> None:
        self.grasps = 0

    def __call__(self):
        def judge(mesh, poses, object_info):
            self.grasps += len(poses)
            return np.asarray(poses)[:, 2, 3] > np.median(np.asarray(poses)[:, 2, 3])

        return judge


def _physics(monkeypatch) -> _Counting:
    fake = _Counting()
    monkeypatch.setattr(J, "physics_function", fake)
    return fake


def test_a_subset_of_at_least_the_kept_gives_the_full_numbers(setup, monkeypatch):  # noqa: F811
    _physics(monkeypatch)
    kw = dict(views=1, samples=30, graspnet_draws=60, baselines=True, judge="physics",
              strategies=("pca", "random"))  # fmt: skip
    full = R.run_evaluation(_cfg(setup, **kw), mesh_lookup=sphere)
    big = R.run_evaluation(_cfg(setup, judge_subset=60, **kw), mesh_lookup=sphere)
    assert [t["method"] for t in full.trials] == [t["method"] for t in big.trials]
    for a, b in zip(full.trials, big.trials, strict=True):
        for k in (*A.SCALARS, "judged", "kept"):
            x, y = a[k], b[k]
            assert (isinstance(x, float) and math.isnan(x) and math.isnan(y)) or x == y, k
        assert _same_budget(a["budget"], b["budget"])
    assert full.summary.keys() == big.summary.keys()


def _same_budget(a: dict, b: dict) -> bool:
    for k, x in a.items():
        if k == "curves":
            for c, xs in x.items():
                np.testing.assert_array_equal(np.asarray(xs), np.asarray(b[k][c]))
        elif not (x == b[k] or (isinstance(x, float) and math.isnan(x) and math.isnan(b[k]))):
            return False
    return True


def test_the_subset_is_small_and_does_not_depend_on_the_runs_order(setup, monkeypatch):  # noqa: F811
    fake = _physics(monkeypatch)
    g84, g42 = str(setup["g84"]), str(setup["g42"])
    kw = dict(views=1, samples=30, baselines=True, judge="physics", judge_subset=3, topk=2,
              strategies=("pca", "random"))  # fmt: skip
    a = R.run_evaluation(_cfg(setup, gonet=(g84, g42), **kw), mesh_lookup=sphere)
    judged_a = fake.grasps
    b = R.run_evaluation(_cfg(setup, gonet=(g42, g84), **kw), mesh_lookup=sphere)
    _assert_same_numbers(_by_run(a), _by_run(b))
    for t in a.trials:
        assert t["judged"] == min(3, t["kept"])
        assert t["budget"]["judged"] == min(3, t["budget"]["kept"])
    # at most the 3 of the subset and the 2 of the top-k per trial reach the judge
    assert 0 < judged_a <= 5 * len(a.trials)
    before = fake.grasps
    full = R.run_evaluation(_cfg(setup, gonet=(g84, g42), **{**kw, "judge_subset": None}),
                            mesh_lookup=sphere)  # fmt: skip
    assert fake.grasps - before > 2 * judged_a  # full judging: far more
    assert sum(t["judged"] for t in full.trials) > sum(t["judged"] for t in a.trials)
    note = judge_note(a.config)
    assert "--judge-subset 3" in note and "physics judge" in note
    assert note in markdown(a)
    assert judge_note(full.config) == judge_note({"judge": "physics"})
    with pytest.raises(ValueError, match="judge_subset must be at least 1"):
        R.run_evaluation(_cfg(setup, judge_subset=0), mesh_lookup=sphere)


def test_evaluate_cli_takes_judge_subset(setup, sourced, tmp_path):  # noqa: F811
    res = CliRunner().invoke(app, [
        "evaluate", str(sourced), "--gonet", str(setup["g84"]), "--graspnet",
        str(setup["gn"]), "--evaluator", str(setup["ev"]), "--objects", "1", "--views", "1",
        "--samples", "10", "--no-baselines", "--strategies", "pca", "--judge-subset", "4",
        "--out", str(tmp_path / "rep")])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "--judge-subset 4" in (tmp_path / "rep" / "report.md").read_text()
    bad = CliRunner().invoke(app, ["evaluate", str(setup["store"]), "--gonet", "x",
                                   "--graspnet", "y", "--evaluator", "z", "--judge-subset", "0",
                                   "--out", str(tmp_path / "r2")])  # fmt: skip
    assert bad.exit_code == 2
