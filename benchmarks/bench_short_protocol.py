"""Shorter shake protocols, chosen out of sample (issue 22's speed aim, docs/physics/
short_protocol.md): for each member of the family stated there, its agreement with FleX on all
grasps of both Acronym fixtures, the steps it simulates and its CPU time a grasp beside the
default's (same process, rounds interleaved), and the choice of the selection rule in both
directions (tuned on one object, scored on the other).

Usage (from the repository root): ``python -m benchmarks.bench_short_protocol [--rounds 3]
[--grasps N] [--json OUT]`` (``--grasps`` = a seeded subset per object, for a quick look; the
study uses all grasps); or ``python benchmarks/run.py --only short_protocol``."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.bench_oracle import SAMPLE
from benchmarks.physics_worker import subset

OBJECTS = {"Mug": SAMPLE, "Table": SAMPLE.parent / "acronym-table"}
ROUNDS = 3
BA_SLACK = 0.02  # the rule: within this of the default's BA on the tuning object
AIM_RATE = 250.0  # grasps/s per core (issue 22)
AIM_BA = 0.75  # on each object (issue 22)


@dataclass(frozen=True)
class Member:
    name: str
    eligible: bool  # controls are reported, never chosen
    settle_s: float
    linear: tuple[int, float, float]  # cycles, Hz, amplitude (m)
    angular: tuple[int, float, float]  # cycles, Hz, amplitude (rad)

    def params(self):
        from acbins.sim.protocol import ShakeParams

        (lc, lf, la), (ac, af, aa) = self.linear, self.angular
        return ShakeParams(settle_s=self.settle_s, linear_cycles=lc, linear_hz=lf,
                           linear_amplitude=la, angular_cycles=ac, angular_hz=af,
                           angular_amplitude=aa)

    def steps(self, dt: float = 0.002) -> int:
        from acbins.sim.protocol import phase_steps

        return sum(phase_steps(self.params(), dt))

    def describe(self) -> str:
        def part(cycles, hz, amp, unit):
            return "none" if cycles == 0 else f"{cycles} x {hz:g} Hz, {amp:g} {unit}"
        return (f"settle {self.settle_s:g} s; linear {part(*self.linear, 'm')}; angular "
                f"{part(*self.angular, 'rad')}")


_D = (5.0, 0.01), (5.0, 0.25)  # the default's frequency and amplitude, linear and angular


def _at(hz: float) -> tuple[tuple[int, float, float], tuple[int, float, float]]:
    """One cycle of each shake at ``hz``, the default's peak accelerations (A f^2 constant)."""
    (f0, a0), (g0, b0) = _D
    return (1, hz, a0 * (f0 / hz) ** 2), (1, hz, b0 * (g0 / hz) ** 2)


NONE = (0, 5.0, 0.0)
# docs/physics/short_protocol.md, "The family": stated before any member was scored
FAMILY = [
    Member("E0 default", True, 0.05, (2, 5.0, 0.01), (2, 5.0, 0.25)),
    Member("E1", True, 0.05, *_at(5.0)),
    Member("E2", True, 0.02, *_at(5.0)),
    Member("E3", True, 0.05, *_at(10.0)),
    Member("E4", True, 0.02, *_at(10.0)),
    Member("E5", True, 0.02, *_at(20.0)),
    Member("C1 linear only", False, 0.05, _at(5.0)[0], NONE),
    Member("C2 angular only", False, 0.05, NONE, _at(5.0)[1]),
    Member("C3 no shake", False, 0.05, NONE, NONE),
    Member("C4 closing only", False, 0.0, NONE, NONE),
]


def _load(root: Path):
    from acbins.sources.acronym import load_mesh, read_grasp_file

    src = read_grasp_file(sorted((root / "grasps").glob("*.h5"))[0], root=root)
    return src, load_mesh(src)


def measure(rounds: int = ROUNDS, n_grasps: int = 0) -> dict:
    """Per object and member: outcomes (round 1), whether later rounds repeated them, mean
    steps simulated, and CPU ms a grasp per round (``n_grasps`` 0 = all grasps)."""
    from acbins.grasps.agreement import confusion
    from acbins.sim.judge import PhysicsJudge

    out: dict = {"rounds": rounds, "load": [os.getloadavg()[0]], "objects": {}}
    data = {n: _load(r) for n, r in OBJECTS.items() if (r / "grasps").is_dir()}
    for name, (src, mesh) in data.items():
        idx = subset(src.n_grasps, n_grasps) if n_grasps else np.arange(src.n_grasps)
        judges = {m.name: PhysicsJudge(mesh, object_info=src.object_info, shake=m.params())
                  for m in FAMILY}
        flex = np.asarray(src.success[idx], bool)
        rows = {m.name: {"cpu_ms": [], "same_each_round": True} for m in FAMILY}
        for k in range(rounds):
            order = FAMILY if k % 2 == 0 else FAMILY[::-1]
            for m in order:
                r = judges[m.name].judge(src.transforms[idx])
                row = rows[m.name]
                row["cpu_ms"].append(1000 * r.sim_cpu_seconds / len(idx))
                if k == 0:
                    c = confusion(r.success[r.known], flex[r.known])
                    row.update(success=r.success, known=r.known, steps=float(
                        np.mean(r.steps_run)), ba=c.balanced_accuracy, kappa=c.kappa,
                        recall=c.recall, specificity=c.specificity, unknown=int(
                            (~r.known).sum()), predicted=c.predicted_positive_rate)
                else:
                    row["same_each_round"] &= bool(np.array_equal(r.success, row["success"])
                                                   and np.array_equal(r.known, row["known"]))
            out["load"].append(os.getloadavg()[0])
        base = rows[FAMILY[0].name]
        for m in FAMILY:
            row = rows[m.name]
            row["cpu_median"] = float(np.median(row["cpu_ms"]))
            # the ratio per round (same load for both), then its median
            row["ratio_to_default"] = float(np.median(np.divide(row["cpu_ms"], base["cpu_ms"])))
            row["same_as_default"] = float(np.mean(row["success"] == base["success"]))
        out["objects"][name] = {"grasps": len(idx), "rows": rows}
    return out


def choose(res: dict) -> dict:
    """The rule of short_protocol.md, both directions: tuned on one object, the eligible
    member with the fewest protocol steps whose BA there is >= the default's - BA_SLACK."""
    objs = list(res["objects"])
    picks = {}
    for tune in objs:
        rows = res["objects"][tune]["rows"]
        floor = rows[FAMILY[0].name]["ba"] - BA_SLACK
        ok = [m for m in FAMILY if m.eligible and rows[m.name]["ba"] >= floor]
        picks[tune] = min(ok, key=lambda m: m.steps()).name
    return picks


def lines_of(res: dict) -> list[str]:
    objs = res["objects"]
    steps = {m.name: m.steps() for m in FAMILY}
    sizes = ", ".join(f"{n} {o['grasps']}" for n, o in objs.items())
    out = [
        f"Command: `python -m benchmarks.bench_short_protocol --rounds {res['rounds']}` (or "
        "`python benchmarks/run.py --only short_protocol`). The family and the selection rule: "
        "docs/physics/short_protocol.md (stated before scoring). Grasps per object "
        f"({sizes}); CPU time of this "
        f"process for the simulation, scene built once, median of {res['rounds']} rounds, the "
        "members' order alternating; load average "
        f"{min(res['load']):.1f}-{max(res['load']):.1f} during the run.",
        "",
        "| object | protocol | steps (protocol) | steps simulated (mean) | BA | kappa | recall | "
        "specificity | unknown | CPU ms a grasp (median; min-max) | x default | grasps/s per "
        "core | same outcome as default |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, o in objs.items():
        for m in FAMILY:
            r = o["rows"][m.name]
            cpu = r["cpu_ms"]
            out.append(
                f"| {name} | {m.name} | {steps[m.name]} | {r['steps']:.0f} | {r['ba']:.3f} | "
                f"{r['kappa']:.3f} | {r['recall']:.3f} | {r['specificity']:.3f} | "
                f"{r['unknown']} | {r['cpu_median']:.2f}; {min(cpu):.2f}-{max(cpu):.2f} | "
                f"{r['ratio_to_default']:.2f} | {1000 / r['cpu_median']:.0f} | "
                f"{r['same_as_default']:.3f} |")
    if not all(r["same_each_round"] for o in objs.values() for r in o["rows"].values()):
        out += ["", "WARNING: some outcomes differed between rounds."]
    if len(objs) == 2:
        picks = choose(res)
        out += ["", "The rule in both directions (fewest steps with BA >= the default's - "
                f"{BA_SLACK} on the tuning object):", "",
                "| tuned on | chosen | BA there (default's) | scored on | BA | kappa | recall | "
                "specificity | grasps/s per core (scored on) | meets BA >= 0.75 and >= 250/s "
                "on both objects |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---|"]
        for tune, other in (tuple(objs), tuple(objs)[::-1]):
            p = picks[tune]
            a, b = objs[tune]["rows"], objs[other]["rows"]
            meets = all(objs[n]["rows"][p]["ba"] >= AIM_BA
                        and 1000 / objs[n]["rows"][p]["cpu_median"] >= AIM_RATE for n in objs)
            out.append(
                f"| {tune} | {p} | {a[p]['ba']:.3f} ({a[FAMILY[0].name]['ba']:.3f}) | {other} | "
                f"{b[p]['ba']:.3f} | {b[p]['kappa']:.3f} | {b[p]['recall']:.3f} | "
                f"{b[p]['specificity']:.3f} | {1000 / b[p]['cpu_median']:.0f} | "
                f"{'yes' if meets else 'no'} |")
    return out


def run() -> list[str]:
    head = ["## Shorter shake protocols, chosen out of sample (issue 22)", ""]
    if not any((r / "grasps").is_dir() for r in OBJECTS.values()):
        return [*head, f"(skipped: the fixtures are absent at {SAMPLE.parent})", ""]
    return [*head, *lines_of(measure()), ""]


def _jsonable(res: dict) -> dict:
    def conv(x):
        if isinstance(x, dict):
            return {k: conv(v) for k, v in x.items()}
        if isinstance(x, np.ndarray):
            return x.astype(int).tolist()
        if isinstance(x, (np.floating, np.integer, np.bool_)):
            return x.item()
        return x
    return conv(res)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rounds", type=int, default=ROUNDS)
    ap.add_argument("--grasps", type=int, default=0, help="seeded subset per object; 0 = all")
    ap.add_argument("--json", type=Path, help="also write the per-grasp results here")
    args = ap.parse_args()
    t0 = time.process_time()
    res = measure(args.rounds, args.grasps)
    print("\n".join(lines_of(res)))
    print(f"\n({time.process_time() - t0:.0f} s CPU)")
    if args.json:
        args.json.write_text(json.dumps(_jsonable(res)))
