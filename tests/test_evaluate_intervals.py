"""`acbins.evaluate.intervals` and `.claims`: bootstrap intervals, pooling, verdicts."""

from __future__ import annotations

import numpy as np
import pytest

from acbins.evaluate import claims as C
from acbins.evaluate import methods as Mth
from acbins.evaluate.intervals import bootstrap_mean, paired_bootstrap, verdict
from acbins.evaluate.run import EvalResult


def test_the_95_interval_covers_a_known_mean_about_95_percent_of_the_time():
    rng = np.random.default_rng(0)
    hits, n = 0, 300
    for _ in range(n):
        x = rng.normal(0.3, 0.1, size=40)
        ci = bootstrap_mean(x, rng, n_boot=400)
        hits += ci["lo"] <= 0.3 <= ci["hi"]
    # percentile bootstrap at n=40 under-covers slightly; 300 trials: +-2.5 points
    assert 0.88 <= hits / n <= 0.99


def test_pairing_removes_the_objects_shared_difficulty():
    rng = np.random.default_rng(1)
    base = rng.uniform(0.1, 0.9, size=30)  # objects differ a lot in difficulty
    a = base + 0.05 + rng.normal(0, 0.01, size=30)
    b = base
    paired = paired_bootstrap(a, b, np.random.default_rng(2))
    assert paired["estimate"] == pytest.approx(a.mean() - b.mean())
    assert paired["lo"] > 0.03 and paired["hi"] < 0.07  # narrow: the shared spread cancels
    # the unpaired intervals of each mean are much wider than the paired difference's
    one = bootstrap_mean(a, np.random.default_rng(3))
    assert one["hi"] - one["lo"] > 5 * (paired["hi"] - paired["lo"])
    assert verdict(paired["lo"], paired["hi"], 0.0) == "holds"
    assert verdict(paired["lo"], paired["hi"], 0.10) == "does not hold"
    ratio = paired_bootstrap(a, b, np.random.default_rng(2), stat="ratio")
    assert ratio["estimate"] == pytest.approx(a.mean() / b.mean()) and ratio["lo"] > 1.0


def test_seeds_widen_the_interval_and_non_finite_objects_drop_out():
    rng = np.random.default_rng(4)
    x = rng.normal(0.5, 0.05, size=20)
    one = bootstrap_mean(x, np.random.default_rng(5))
    seeds = np.stack([x - 0.1, x, x + 0.1])  # seed-to-seed shifts of 10 points
    many = bootstrap_mean(seeds, np.random.default_rng(5))
    assert many["estimate"] == pytest.approx(one["estimate"])
    assert many["hi"] - many["lo"] > 2 * (one["hi"] - one["lo"])
    y = x.copy()
    y[3] = np.nan
    assert bootstrap_mean(y, np.random.default_rng(5))["objects"] == 19
    with pytest.raises(ValueError, match="same objects"):
        paired_bootstrap(x, x[:5], rng)


@pytest.mark.parametrize(
    ("lo", "hi", "margin", "want"),
    [(0.01, 0.2, 0.0, "holds"), (0.0, 0.2, 0.0, "holds"), (-0.2, -0.01, 0.0, "does not hold"),
     (-0.1, 0.1, 0.0, "inconclusive"), (0.05, 0.12, 0.10, "inconclusive"),
     (float("nan"), 0.1, 0.0, "inconclusive")],
)  # fmt: skip
def test_verdicts(lo, hi, margin, want):
    assert verdict(lo, hi, margin) == want


def test_a_tie_does_not_make_an_above_claim_hold():
    assert verdict(0.0, 0.0, 0.0) == "holds"  # "at least": a tie satisfies it
    assert verdict(0.0, 0.0, 0.0, strict=True) == "does not hold"  # "above": it does not
    assert verdict(0.0, 0.1, 0.0, strict=True) == "inconclusive"
    assert verdict(0.01, 0.1, 0.0, strict=True) == "holds"


def test_seed_groups_pool_runs_of_one_resolution_and_graspnet_seeds():
    assert C.seed_group("gonet[y8p4#2]/pca") == "gonet[y8p4]/pca"
    assert C.seed_group("graspnet#3[y8p4#2]/random+refine") == "graspnet[y8p4]/random+refine"
    ms = Mth.method_names(["y8p4", "y8p4#2"], graspnets=["", "#2"])
    g = C.groups(ms)
    assert g["gonet[y8p4]/pca"] == ["gonet[y8p4]/pca", "gonet[y8p4#2]/pca"]
    assert g["graspnet"] == ["graspnet", "graspnet#2"]
    # each GraspNet run once: its filtered rows do not repeat under every GoNet run (issue 25)
    assert g["graspnet[y8p4]/pca"] == ["graspnet[y8p4]/pca", "graspnet#2[y8p4]/pca"]
    # a report written before issue 25 repeated them: the copies are counted once
    old = [*ms, "graspnet[y8p4#2]/pca", "graspnet#2[y8p4#2]/pca"]
    assert C.groups(old)["graspnet[y8p4]/pca"] == g["graspnet[y8p4]/pca"]
    assert C.run_key("graspnet#2[y8p4#3]/random+refine") == "graspnet#2[y8p4]/random+refine"


def _result(gap: float, n_obj: int = 12) -> EvalResult:
    """GoNet (two seeds) beats GraspNet's top-k by ``gap`` on every object, keeps 99%."""
    labels = ["y8p4", "y8p4#2"]
    methods = Mth.method_names(labels, baselines=True)
    rng = np.random.default_rng(0)
    base = rng.uniform(0.2, 0.6, size=n_obj)
    objs = [f"o{k}" for k in range(n_obj)]
    po = {m: {o: {"topk_success": base[j], "ratio_kept": 0.1, "coverage": 0.3, "auc": 0.1}
              for j, o in enumerate(objs)} for m in methods}  # fmt: skip
    for m in methods:
        if m.startswith("gonet"):
            for j, o in enumerate(objs):
                po[m][o].update(topk_success=base[j] + gap + rng.normal(0, 0.005),
                                ratio_kept=0.99)  # fmt: skip
    runs = {"gonet": {lab: lab for lab in labels}, "graspnet": "g", "evaluator": "e"}
    return EvalResult(config={"seed": 0}, runs=runs, methods=methods, per_object=po)


def test_claims_give_verdicts_from_their_intervals():
    rows = {r["key"]: r for r in C.claims(_result(0.08))}
    assert rows["gonet_vs_graspnet"]["verdict"] == "holds"
    assert rows["gonet_vs_graspnet"]["seeds_a"] == 2 and rows["gonet_vs_graspnet"]["seeds_b"] == 1
    assert rows["aim_in_bin"]["verdict"] == "holds"  # 99% on every object
    assert rows["aim_vs_bin_mean"]["verdict"] == "does not hold"  # +8, margin 10 points
    assert rows["pca_vs_random"]["verdict"] == "inconclusive"  # identical methods: ~0
    assert rows["aim_coverage"]["estimate"] == pytest.approx(1.0)
    assert "refined_vs_graspnet" not in rows  # no refined rows in this result
    lines = "\n".join(C.markdown(list(rows.values())))
    assert "**holds**" in lines and "**does not hold**" in lines and "**inconclusive**" in lines
    rows = {r["key"]: r for r in C.claims(_result(-0.08))}
    assert rows["gonet_vs_graspnet"]["verdict"] == "does not hold"


def test_pooled_intervals_cover_every_pooled_method():
    res = _result(0.05)
    pooled = C.pooled_intervals(res)
    assert set(pooled) == set(C.groups(res.methods))
    p = pooled["gonet[y8p4]/pca"]["topk_success"]
    assert p["seeds"] == 2 and p["lo"] <= p["estimate"] <= p["hi"]
    assert "| gonet[y8p4]/pca | 2 |" in "\n".join(C.pooled_markdown(pooled))


def test_only_runs_that_differ_in_the_seed_pool():
    base = {"model": "gonet", "ny": 8, "np": 4, "kl_schedule": "constant", "seed": 0, "out": "a"}
    labels = ["y8p4", "y8p4#2", "y8p4#3", "y4p2"]
    configs = [base, base | {"seed": 1, "out": "b"}, base | {"kl_schedule": "warmup"},
               base | {"ny": 4, "np": 2}]  # fmt: skip
    mapping = C.seed_groups(labels, configs)
    assert mapping == {"y8p4": "y8p4", "y8p4#2": "y8p4", "y8p4#3": "y8p4#3", "y4p2": "y4p2"}
    g = C.groups(Mth.method_names(labels, graspnets=["", "#2"]), mapping)
    assert g["gonet[y8p4]/pca"] == ["gonet[y8p4]/pca", "gonet[y8p4#2]/pca"]
    assert g["gonet[y8p4#3]/pca"] == ["gonet[y8p4#3]/pca"]  # another model, not a seed
    assert g["graspnet[y8p4]/pca"] == ["graspnet[y8p4]/pca", "graspnet#2[y8p4]/pca"]


def test_pool_ignore_pools_runs_that_differ_only_in_the_named_setting():
    base = {"model": "gonet", "ny": 8, "np": 4, "epochs": 1000, "seed": 0, "out": "a"}
    labels = ["y8p4", "y8p4#2", "y8p4#3"]
    configs = [base, base | {"seed": 1, "epochs": 11}, base | {"seed": 2, "lr": 0.1}]
    assert C.seed_groups(labels, configs)["y8p4#2"] == "y8p4#2"  # epochs differ: not pooled
    mapping = C.seed_groups(labels, configs, ignore=("epochs",))
    assert mapping == {"y8p4": "y8p4", "y8p4#2": "y8p4", "y8p4#3": "y8p4#3"}  # lr still counts
    assert C.seed_key(configs[0], ("epochs",)) == C.seed_key(configs[1], ("epochs",))


def test_claims_from_an_existing_report_json(tmp_path, capsys):
    import json
    import sys

    from conftest import ROOT

    from acbins.evaluate.report import jsonable

    sys.path.insert(0, str(ROOT / "scripts"))
    from claims_from_report import main

    res = _result(0.08)
    doc = jsonable(res.as_dict())
    doc["runs"].pop("seed_groups", None)  # an older report: every GoNet run its own model
    (tmp_path / "report.json").write_text(json.dumps(doc))
    assert main([str(tmp_path / "report.json"), "--out", str(tmp_path / "c.md")]) == 0
    text = (tmp_path / "c.md").read_text()
    assert "`y8p4#2`" in text and "**holds**" in text  # two models here, not two seeds
    (tmp_path / "bad.json").write_text("{}")
    assert main([str(tmp_path / "bad.json")]) == 2


def test_a_comparison_that_is_a_claim_gets_the_claims_numbers(tmp_path):
    import json
    import sys

    from conftest import ROOT

    from acbins.evaluate.report import jsonable

    sys.path.insert(0, str(ROOT / "scripts"))
    from claims_from_report import main

    res = _result(0.08)
    res.runs["seed_groups"] = {"y8p4": "y8p4", "y8p4#2": "y8p4"}  # two seeds of one model
    (tmp_path / "report.json").write_text(json.dumps(jsonable(res.as_dict())))
    out = tmp_path / "c.md"
    assert main([str(tmp_path / "report.json"), "--out", str(out), "--compare",
                 "gonet[y8p4]/pca", "graspnet", "topk_success", "--compare",
                 "gonet[y8p4]/random", "graspnet", "topk_success"]) == 0  # fmt: skip
    claim = {r["key"]: r for r in C.claims(res)}["gonet_vs_graspnet"]
    rows = [x for x in out.read_text().split("## Comparisons asked")[1].splitlines()
            if x.startswith("| gonet[y8p4]/")]  # fmt: skip
    two = claim["intervals"]["two_level"]
    assert f"[{two['lo']:+.4f}, {two['hi']:+.4f}]" in rows[0]  # the claim's, not a new draw
    assert f"{claim['estimate']:+.4f}" in rows[0]
    assert rows[1].startswith("| gonet[y8p4]/random | graspnet |")  # no claim: its own bootstrap
    assert rows[1].endswith("| holds |")


def test_claims_from_report_pairs_an_older_reports_runs_by_their_configs(tmp_path):
    import json
    import sys

    from conftest import ROOT

    from acbins.evaluate.report import jsonable

    sys.path.insert(0, str(ROOT / "scripts"))
    from claims_from_report import main

    res = _result(0.08)
    res.runs.update(gonet={"y8p4": "runs/g0/last.pt", "y8p4#2": "runs/g1/last.pt"},
                    graspnet="runs/n1/last.pt", graspnet_seeds=["runs/n0/last.pt"],
                    seed_groups={"y8p4": "y8p4", "y8p4#2": "y8p4"})  # fmt: skip
    res.methods = [*res.methods, "graspnet#2"]
    for o, v in res.per_object["graspnet"].items():
        res.per_object.setdefault("graspnet#2", {})[o] = dict(v)
    for name, seed in (("g0", 0), ("g1", 1), ("n0", 0), ("n1", 1)):
        (tmp_path / "runs" / name).mkdir(parents=True)
        (tmp_path / "runs" / name / "config.json").write_text(json.dumps({"train": {"seed": seed}}))
    (tmp_path / "report.json").write_text(json.dumps(jsonable(res.as_dict())))
    out = tmp_path / "c.md"
    assert main([str(tmp_path / "report.json"), "--out", str(out)]) == 0
    assert "2/2 paired" not in out.read_text()  # no seeds recorded: unpaired
    assert main([str(tmp_path / "report.json"), "--out", str(out),
                 "--runs-dir", str(tmp_path / "runs")]) == 0  # fmt: skip
    assert "2/2 paired" in out.read_text()  # GoNet seed s with GraspNet seed s


def _row(key: str, estimate: float, lo: float, hi: float, verdict: str, **kw) -> dict:
    return {"key": key, "kind": kw.get("kind", "paper"), "resolution": "y8p4",
            "claim": f"claim {key}", "metric": kw.get("metric", "topk_success"),
            "stat": kw.get("stat", "diff"), "estimate": estimate, "lo": lo, "hi": hi,
            "objects": 30, "interval": "two_level",
            "intervals": {"two_level": {"lo": lo, "hi": hi, "n": 30}}, "verdict": verdict}


def test_side_by_side_puts_each_cells_verdict_in_its_column():
    phys = [_row("a", 0.05, 0.01, 0.09, "holds"), _row("b", 1.5, 1.1, 2.0, "holds", stat="ratio",
            metric="coverage_k30", kind="fair")]  # fmt: skip
    orac = [_row("a", -0.02, -0.06, 0.01, "inconclusive"),
            _row("c", 0.0, -0.1, -0.01, "does not hold")]
    lines = C.side_by_side({"physics": phys, "oracle": orac})
    assert lines[0] == "| claim | kind | physics | oracle |"
    body = {ln.split(" | ")[0]: ln for ln in lines[2:]}
    assert len(body) == 3  # a, b, c: every claim of either cell once
    a = body["| claim a (`y8p4`)"].split(" | ")
    assert a[2] == "+5.0 pt [+1.0 pt, +9.0 pt] (n=30) two-level: **holds**"
    assert a[3].startswith("-2.0 pt [-6.0 pt, +1.0 pt] (n=30) two-level: **inconclusive**")
    assert "1.50x [1.10x, 2.00x]" in body["| claim b (`y8p4`)"]
    assert body["| claim b (`y8p4`)"].endswith("| not measured |")  # no b in the oracle cell
    assert "| not measured |" in body["| claim c (`y8p4`)"]


def test_claims_side_by_side_script(tmp_path, capsys):
    import json
    import sys

    from conftest import ROOT

    sys.path.insert(0, str(ROOT / "scripts"))
    from claims_side_by_side import main

    (tmp_path / "p.json").write_text(json.dumps({"claims": [_row("a", 0.05, 0.01, 0.09, "holds")]}))
    assert main([f"phys={tmp_path / 'p.json'}", "--out", str(tmp_path / "s.md")]) == 0
    assert "**holds**" in (tmp_path / "s.md").read_text()
    (tmp_path / "bad.json").write_text("{}")
    assert main([f"x={tmp_path / 'bad.json'}"]) == 2
    assert "bad.json" in capsys.readouterr().err
