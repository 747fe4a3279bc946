"""`acbins.evaluate.design` and the claims built on it: seed counting and pairing on
constructed reports whose answers are known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acbins.evaluate import claims as C
from acbins.evaluate import methods as Mth
from acbins.evaluate.design import by_category, compare, pair_seeds
from acbins.evaluate.run import EvalResult

T_975_2 = 4.302652729911275  # Student t, 97.5% quantile, 2 degrees of freedom


def test_pairing_by_training_seed_cancels_the_shared_training_set():
    rng = np.random.default_rng(0)
    n_obj = 20
    obj = rng.uniform(0.2, 0.6, n_obj)  # an easy object is easy for both
    shift = np.array([0.3, 0.0, -0.3])  # seed s's training set: lucky or not, for both models
    b = obj[None] + shift[:, None]
    a = b + 0.05  # A is B + 5 points on every object and every seed
    paired = compare(a, b, np.random.default_rng(1), seeds_a=[0, 1, 2], seeds_b=[0, 1, 2])
    assert paired["paired"] and paired["estimate"] == pytest.approx(0.05)
    for level in ("objects", "seeds", "two_level"):
        iv = paired["intervals"][level]
        assert iv["lo"] == pytest.approx(0.05) and iv["hi"] == pytest.approx(0.05), level
    # B's seeds listed in another order pair the same way (by seed, not by position)
    again = compare(a, b[::-1], np.random.default_rng(1), seeds_a=[0, 1, 2], seeds_b=[2, 1, 0])
    assert again["intervals"]["two_level"]["hi"] == pytest.approx(0.05)
    # unknown seeds: resampled independently, the shared shift no longer cancels
    unpaired = compare(a, b, np.random.default_rng(1))
    iv = unpaired["intervals"]["two_level"]
    assert not unpaired["paired"] and iv["lo"] < 0.0 < iv["hi"]


def test_the_seed_interval_is_a_t_interval_over_the_per_seed_differences():
    d = np.array([-0.023, -0.004, -0.199])  # the three top-k differences
    a = np.tile(d[:, None], (1, 30))  # every object the same difference in a seed
    b = np.zeros_like(a)
    c = compare(a, b, np.random.default_rng(0), seeds_a=[0, 1, 2], seeds_b=[0, 1, 2])
    half = T_975_2 * d.std(ddof=1) / math.sqrt(3)
    iv = c["intervals"]["seeds"]
    assert iv["n"] == 3 and iv["lo"] == pytest.approx(d.mean() - half)
    assert iv["hi"] == pytest.approx(d.mean() + half) and iv["lo"] < 0 < iv["hi"]
    # objects resampled with the runs fixed: no object varies, so the interval is a point
    assert c["intervals"]["objects"]["lo"] == pytest.approx(d.mean())


def test_the_category_bootstrap_resamples_categories():
    cats = ["A"] * 10 + ["B"] * 10 + ["C"] * 10
    diff = np.repeat([0.1, 0.2, 0.3], 10)  # constant within a category
    c = compare(diff[None], np.zeros((1, 30)), np.random.default_rng(0), categories=cats)
    iv = c["intervals"]["categories"]
    # means of 3 categories drawn with replacement: 0.1 (all A, 1/27 > 2.5%) to 0.3 (all C)
    assert iv["n"] == 3 and iv["lo"] == pytest.approx(0.1) and iv["hi"] == pytest.approx(0.3)
    assert c["intervals"]["objects"]["hi"] - c["intervals"]["objects"]["lo"] < 0.15  # 30 objects
    assert math.isnan(compare(diff[None], None, np.random.default_rng(0))["intervals"][
        "categories"]["lo"])  # fmt: skip


def test_by_category_is_the_statistic_within_each_category():
    cats = ["A"] * 4 + ["B"] * 6
    b = np.full((2, 10), 0.5)
    a = b + np.repeat([0.1, -0.2], [4, 6])[None]  # +10 points in A, -20 in B, both seeds
    a[1, 0] = np.nan  # an object missing in one run drops out of both models
    got = by_category(a, b, cats, seeds_a=[0, 1], seeds_b=[1, 0])
    assert list(got) == ["A", "B"]
    assert got["A"] == {"estimate": pytest.approx(0.1), "objects": 3}
    assert got["B"] == {"estimate": pytest.approx(-0.2), "objects": 6}
    ratio = by_category(a + 0.5, b, cats, stat="ratio")
    assert ratio["A"]["estimate"] == pytest.approx(1.1 / 0.5)
    level = by_category(b, None, cats, stat="level")
    assert level["B"]["estimate"] == pytest.approx(0.5)
    # pairing: B's second seed is lucky on every object; paired by seed, not by position
    b2 = np.stack([np.full(10, 0.5), np.full(10, 0.9)])
    a2 = b2[::-1] + 0.05
    assert by_category(a2, b2, cats, seeds_a=[1, 0], seeds_b=[0, 1])["B"]["estimate"] == \
        pytest.approx(0.05)  # fmt: skip
    with pytest.raises(ValueError, match="one category per object"):
        by_category(a, b, cats[:-1])


def test_pair_seeds():
    assert pair_seeds([0, 1, 2], [2, 0, 1]) == ([0, 1, 2], [1, 2, 0])
    assert pair_seeds([0, 1, 2], [0, 1]) == ([0, 1], [0, 1])  # seed 2 has no partner
    assert pair_seeds([0, 1], [None, 1]) is None and pair_seeds([0, 1], [5]) is None
    assert pair_seeds([0, 0], [0, 1]) is None


def _old_style_report(gap_per_seed=(0.02, 0.004, 0.2)) -> EvalResult:
    """Issue 13's layout: 3 GoNet seeds (y8p4, y8p4#2, y8p4#3: training seeds 0, 1, 2) and 3
    GraspNet seeds, GraspNet filtered repeated under every GoNet label (9 rows per strategy, 3
    runs). GoNet's top-k is GraspNet's minus the seed's gap on every object, and the seed's
    training set shifts both models alike."""
    labels = ["y8p4", "y8p4#2", "y8p4#3"]
    sfx = ["", "#2", "#3"]
    methods = [f"gonet[{lab}]/{s}" for lab in labels for s in ("pca", "random")]
    methods += [f"graspnet{g}" for g in sfx]
    methods += [f"graspnet{g}[{lab}]/pca" for g in sfx for lab in labels]  # the copies
    objs = [f"Mug_{k}" if k < 10 else f"Bowl_{k}" for k in range(20)]
    rng = np.random.default_rng(3)
    base = rng.uniform(0.3, 0.6, len(objs))
    shift = [0.2, 0.0, -0.2]
    po: dict = {m: {} for m in methods}
    for s in range(3):
        for j, o in enumerate(objs):
            g = base[j] + shift[s]
            po[f"graspnet{sfx[s]}"][o] = {"topk_success": g}
            po[f"gonet[{labels[s]}]/pca"][o] = {"topk_success": g - gap_per_seed[s],
                                                "ratio_kept": 0.99, "coverage": 0.3}  # fmt: skip
            po[f"gonet[{labels[s]}]/random"][o] = {"topk_success": g, "ratio_kept": 0.99}
            for lab in labels:  # the same run under every GoNet label
                po[f"graspnet{sfx[s]}[{lab}]/pca"][o] = {"ratio_kept": 0.08, "coverage": 0.2}
    runs = {
        "gonet": {lab: lab for lab in labels}, "graspnet": "g",
        "seed_groups": {lab: "y8p4" for lab in labels},
        "ids": {"gonet": {lab: {"train_seed": s} for s, lab in enumerate(labels)},
                "graspnet": {f"graspnet{g}": {"train_seed": s} for s, g in enumerate(sfx)}},
    }  # fmt: skip
    return EvalResult(config={"seed": 0}, runs=runs, methods=methods, per_object=po)


def test_claims_count_each_run_once_pair_seeds_and_name_their_interval():
    res = _old_style_report()
    rows = {r["key"]: r for r in C.claims(res)}
    kept = rows["kept_vs_filtered"]
    assert kept["seeds_a"] == 3 and kept["seeds_b"] == 3  # not 9: the copies count once
    assert kept["paired"] and kept["interval"] == "two_level"
    top = rows["gonet_vs_graspnet"]
    gaps = np.array([0.02, 0.004, 0.2])
    assert top["estimate"] == pytest.approx(-gaps.mean())
    assert top["paired"] and top["seeds_b"] == 3
    # paired by seed, objects cancel: the objects interval is a point, wholly below zero
    assert top["intervals"]["objects"]["hi"] == pytest.approx(-gaps.mean())
    assert top["verdicts"]["objects"] == "does not hold"
    # the seeds (t) interval over (-2, -0.4, -20) points straddles zero
    assert top["intervals"]["seeds"]["lo"] < 0 < top["intervals"]["seeds"]["hi"]
    # two-level: the seeds resampled together; its bounds are the extreme seeds' gaps
    two = top["intervals"]["two_level"]
    assert two["lo"] == pytest.approx(-0.2) and two["hi"] == pytest.approx(-0.004)
    assert top["verdict"] == top["verdicts"]["two_level"] == "does not hold"
    # on a split by category the categories interval is the one used (2 categories here)
    cat = {r["key"]: r for r in C.claims(res, heldout="categories")}["gonet_vs_graspnet"]
    assert cat["interval"] == "categories" and cat["intervals"]["categories"]["n"] == 2
    md = "\n".join(C.markdown(list(rows.values())))
    assert "| two-level |" in md and "3/3 paired" in md
    # per category: GoNet's gap is the same in Mug and Bowl (every object), below 0 in both
    bycat = cat["by_category"]
    assert set(bycat) == {"Bowl", "Mug"} and bycat["Mug"]["objects"] == 10
    assert bycat["Bowl"]["estimate"] == pytest.approx(-gaps.mean())
    table = "\n".join(C.by_category_markdown(list({r["key"]: r for r in C.claims(
        res, heldout="categories")}.values())))  # fmt: skip
    line = next(x for x in table.splitlines() if x.startswith("| GoNet (PCA bins) above"))
    assert "| 0 of 2 |" in line and "(10)" in line
    line = next(x for x in table.splitlines() if x.startswith("| GoNet keeps more"))
    assert "| 2 of 2 |" in line
    assert "3 distinct resamples" in table and "p = 0.25" in table
    assert C.by_category_markdown([{k: v for k, v in cat.items() if k != "by_category"}]) == []
    assert C.by_category_markdown(list(rows.values())) == []  # a split by object: no section


def test_new_reports_have_one_filtered_row_per_graspnet_run():
    ms = Mth.method_names(["y8p4", "y8p4#2", "y8p4#3"], graspnets=["", "#2", "#3"])
    assert len(C.groups(ms)["graspnet[y8p4]/pca"]) == 3


def test_report_md_has_the_per_category_table_only_on_a_split_by_category():
    from acbins.evaluate.report import markdown

    res = _old_style_report()
    res.config.update(store="s.zarr", objects="test", views=1, samples=400, topk=20,
                      topk_samples=400, max_distance=0.02, max_angle_deg=10.0)  # fmt: skip
    res.runs["evaluator"] = "e"
    for po in res.per_object.values():
        for v in po.values():
            v.setdefault("success", 0.5)
            v.setdefault("ratio_kept", 0.5)
    assert "## Per category" not in markdown(res)
    res.heldout = "categories"
    text = markdown(res)
    assert "## Per category" in text and "| Bowl | Mug |" in text
