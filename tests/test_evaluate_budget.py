"""`acbins.evaluate.budget`: equal-budget coverage on a toy method whose coverage is known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acbins.evaluate import budget as Bu
from acbins.evaluate.report import _budget_rows, budget_markdown
from acbins.evaluate.run import EvalResult


def _poses(xs: np.ndarray) -> np.ndarray:
    """Grasps at ``(x, 0, 0.5)``, all approaching along the camera's +z."""
    T = np.tile(np.eye(4), (len(xs), 1, 1))
    T[:, 0, 3] = xs
    T[:, 2, 3] = 0.5
    return T


def _toy(n_targets: int = 10, keep_every: int = 4):
    """Targets 10 cm apart; the toy method's draw ``j`` lands on target ``j // keep_every`` and
    only every ``keep_every``-th draw is kept (in the asked bin); of the kept ones, those on an
    even target succeed. So after ``d`` draws it covers ceil(d / keep_every) targets, after
    ``k`` kept ``k`` targets, and success-covers the even ones among them."""
    targets = _poses(0.1 * np.arange(n_targets))
    j = np.arange(n_targets * keep_every)
    samples = _poses(0.1 * (j // keep_every) + 0.001)  # 1 mm off: within 2 cm
    kept = j % keep_every == 0
    success = (j // keep_every) % 2 == 0
    return targets, samples, kept, success


def test_toy_method_has_its_known_coverage_against_draws_and_kept():
    targets, samples, kept, success = _toy()
    rec = Bu.trial_budget(targets, samples, kept, success, draw_budgets=(1, 2, 5, 8, 40, 41),
                          kept_budgets=(1, 3, 10, 11))  # fmt: skip
    c = rec["curves"]
    # d draws: draws 0, 4, 8, ... are kept, so ceil(d / 4) targets; 41 > 40 draws: not measured
    assert c["coverage_draws"][:5] == pytest.approx([0.1, 0.1, 0.2, 0.2, 1.0])
    assert math.isnan(c["coverage_draws"][5])
    # k kept: k targets; 11 > the 10 kept: not reached
    assert c["coverage_kept"][:3] == pytest.approx([0.1, 0.3, 1.0])
    assert math.isnan(c["coverage_kept"][3])
    # success-coverage: the even targets among those covered (targets 0, 2, 4, ...)
    assert c["success_coverage_kept"][:3] == pytest.approx([0.1, 0.2, 0.5])
    assert c["success_coverage_draws"][:5] == pytest.approx([0.1, 0.1, 0.1, 0.1, 0.5])
    assert rec["draws"] == 40 and rec["kept"] == 10 and rec["successes"] == 5
    assert rec["yield"] == pytest.approx(0.25)  # 4 draws per in-bin grasp
    assert rec["success_yield"] == pytest.approx(5 / 40)  # 8 draws per successful one
    assert rec["coverage_k30"] != rec["coverage_k30"]  # 30 kept: not reached (NaN)


def test_a_method_that_keeps_every_draw_has_equal_draw_and_kept_curves():
    targets, samples, _, success = _toy(keep_every=1)
    kept = np.ones(len(samples), dtype=bool)
    rec = Bu.trial_budget(targets, samples, kept, success, draw_budgets=(1, 5, 10),
                          kept_budgets=(1, 5, 10))  # fmt: skip
    assert rec["curves"]["coverage_draws"] == rec["curves"]["coverage_kept"] == [0.1, 0.5, 1.0]


def test_first_cover_respects_the_tolerances_and_no_targets_is_nan():
    targets = _poses(np.array([0.0]))
    far = _poses(np.array([0.05]))  # 5 cm: not within 2 cm
    assert Bu.first_cover(targets, far, np.ones(1, bool)).tolist() == [1]  # never: len(samples)
    assert Bu.first_cover(targets, far, np.zeros(1, bool)).tolist() == [1]
    empty = np.zeros((0, 4, 4))
    rec = Bu.trial_budget(empty, far, np.ones(1, bool), np.ones(1, bool))
    assert all(math.isnan(x) for x in rec["curves"]["coverage_draws"])


def _toy_result() -> EvalResult:
    """Two methods on two objects: 'gonet[y8p4]/pca' keeps every draw (its curves against
    draws and kept are equal), 'graspnet[y8p4]/pca' keeps every 4th."""
    trials = []
    for o in ("a", "b"):
        for m, every in (("gonet[y8p4]/pca", 1), ("graspnet[y8p4]/pca", 4)):
            targets, samples, kept, success = _toy(keep_every=every)
            rec = Bu.trial_budget(targets, samples, kept, success)
            trials.append({"method": m, "object": o, "view": 0, "budget": rec,
                           **{k: rec[k] for k in Bu.SCALARS}})  # fmt: skip
    methods = ["gonet[y8p4]/pca", "graspnet[y8p4]/pca"]
    res = EvalResult(config={"samples": 40}, runs={"gonet": {"y8p4": "g"}}, methods=methods,
                     trials=trials)  # fmt: skip
    res.budget = Bu.method_curves(trials, methods)
    return res


def test_method_curves_and_the_report_section_give_draws_per_grasp():
    res = _toy_result()
    g, f = res.budget["gonet[y8p4]/pca"], res.budget["graspnet[y8p4]/pca"]
    assert g["draws_per_kept"] == pytest.approx(1.0) and f["draws_per_kept"] == pytest.approx(4.0)
    assert f["draws_per_success"] == pytest.approx(8.0)
    j = Bu.KEPT_BUDGETS.index(10)
    assert g["coverage_kept"][j] == pytest.approx(1.0) == f["coverage_kept"][j]  # equal kept
    d = Bu.DRAW_BUDGETS.index(10)
    assert g["coverage_draws"][d] == pytest.approx(1.0)
    assert f["coverage_draws"][d] == pytest.approx(0.3)  # 10 draws: 3 kept
    rows = dict(_budget_rows(res))
    assert rows["graspnet[y8p4]/pca"]["runs"] == 1
    md = "\n".join(budget_markdown(res))
    assert "| graspnet[y8p4]/pca | 1 | 4.0 | 8.0 |" in md and "## Equal budgets" in md


def test_draw_order_interleaves_bins_asked_in_blocks():
    asked = np.array([5, 5, 5, 9, 9, 9])  # PCA: +v2's bin for the first half, -v2's after
    assert Bu.draw_order(asked).tolist() == [0, 3, 1, 4, 2, 5]
    assert Bu.draw_order(np.array([7, 7, 7])).tolist() == [0, 1, 2]  # one bin: unchanged
    assert Bu.draw_order(np.array([1, 2, 2, 2])).tolist() == [0, 1, 2, 3]
    # two targets, one per bin, each covered by every sample asked its bin: in draw order
    # the block layout would cover bin 9's target only after half the draws
    targets = _poses(np.array([0.0, 0.5]))
    samples = _poses(np.where(asked == 5, 0.0, 0.5))
    o = Bu.draw_order(asked)
    keep = np.ones(6, dtype=bool)
    rec = Bu.trial_budget(targets, samples[o], keep, keep, draw_budgets=(2,), kept_budgets=(2,))
    assert rec["curves"]["coverage_draws"] == [1.0] == rec["curves"]["coverage_kept"]


def test_a_success_budget_some_trial_reached_unjudged_is_not_measured():
    """With a judged subset, a trial that kept more than the judged samples by `d` draws has no
    success-coverage there; averaging the others would keep only the trials that kept few (a
    harder subset), so the method has none at `d` either, while coverage stays measured."""
    targets, samples, kept, success = _toy(keep_every=4)  # 40 draws, 10 kept
    full = Bu.trial_budget(targets, samples, kept, success)
    judged = np.zeros(len(kept), bool)
    judged[:12] = True  # the first 3 kept samples (draws 0, 4, 8) judged
    part = Bu.trial_budget(targets, samples, kept, success, judged=judged)
    trials = [{"method": "m", "object": o, "view": 0, "budget": b}
              for o, b in (("a", full), ("b", part))]  # fmt: skip
    rec = Bu.method_curves(trials, ["m"])["m"]
    d10, d25 = Bu.DRAW_BUDGETS.index(10), Bu.DRAW_BUDGETS.index(25)
    # 10 draws lie within b's judged prefix (draws 0-11): both trials count
    assert rec["success_coverage_draws_objects"][d10] == 2
    assert rec["success_coverage_draws"][d10] == pytest.approx(0.2)  # targets 0 and 2 of 3
    # 25 draws hold 7 kept, 4 of them unjudged in b: not measured; coverage is
    assert math.isnan(rec["success_coverage_draws"][d25])
    assert rec["success_coverage_draws_objects"][d25] == 0
    assert rec["coverage_draws"][d25] == pytest.approx(0.7)
    assert rec["coverage_draws_objects"][d25] == 2
    k5 = Bu.KEPT_BUDGETS.index(5)  # 5 kept: b reached it with 2 of them unjudged
    assert math.isnan(rec["success_coverage_kept"][k5])
    assert rec["coverage_kept"][k5] == pytest.approx(0.5)
    # the oracle case (every kept sample judged) is unchanged
    alone = Bu.method_curves(trials[:1], ["m"])["m"]
    assert alone["success_coverage_draws"][d25] == pytest.approx(
        full["curves"]["success_coverage_draws"][d25])
