"""`benchmarks/bench_short_protocol.py` runs the family and the rule that
docs/physics/short_protocol.md states (before scoring): its step counts and its choice."""

from __future__ import annotations

import importlib
import sys

from conftest import ROOT

sys.path.insert(0, str(ROOT))  # `benchmarks` is not installed (as in test_bench_run.py)
bench = importlib.import_module("benchmarks.bench_short_protocol")

# docs/physics/short_protocol.md, the two family tables: name -> protocol steps at 2 ms
STATED = {"E0 default": 525, "E1": 325, "E2": 310, "E3": 225, "E4": 210, "E5": 160,
          "C1 linear only": 225, "C2 angular only": 225, "C3 no shake": 125,
          "C4 closing only": 100}


def test_the_family_is_the_stated_one():
    assert {m.name: m.steps() for m in bench.FAMILY} == STATED
    doc = (ROOT / "docs" / "physics" / "short_protocol.md").read_text()
    for m in bench.FAMILY:
        assert f"| {m.name} |" in doc and f"| {STATED[m.name]} |" in doc
    default = bench.FAMILY[0].params()
    from acbins.sim.protocol import ShakeParams

    assert default == ShakeParams()  # E0 is the judge's default protocol, unchanged
    for m in bench.FAMILY[1:]:  # equal peak accelerations: amplitude x frequency^2 kept
        p = m.params()
        if p.linear_cycles:
            assert abs(p.linear_amplitude * p.linear_hz ** 2 - 0.01 * 25) < 1e-12
        if p.angular_cycles:
            assert abs(p.angular_amplitude * p.angular_hz ** 2 - 0.25 * 25) < 1e-12
        assert p.close_s == default.close_s  # the closing is never shortened


def _res(ba: dict[str, dict[str, float]]) -> dict:
    return {"objects": {o: {"rows": {n: {"ba": b} for n, b in rows.items()}}
                        for o, rows in ba.items()}}


def test_the_rule_takes_the_shortest_eligible_member_within_the_slack():
    base = {m.name: 0.5 for m in bench.FAMILY}
    mug = {**base, "E0 default": 0.80, "E1": 0.79, "E3": 0.781, "E5": 0.77,
           "C4 closing only": 0.85}  # a control is never chosen, however good
    table = {**base, "E0 default": 0.76, "E2": 0.70}
    picks = bench.choose(_res({"Mug": mug, "Table": table}))
    assert picks == {"Mug": "E3", "Table": "E0 default"}
