"""Relabel an Acronym-style folder with a judge (the geometric oracle or the MuJoCo physics
judge) and compare with the folder's own labels (`acbins check-labels`): how a user learns what
a judge is worth on their data. For the physics judge, its four motion measures are also
compared with the file's FleX measures of the same name (Spearman rank correlation: FleX's
scale and ours need not match, their order should)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from acbins.errors import SourceError
from acbins.grasps.agreement import Agreement, Confusion, confusion
from acbins.grasps.judges import JudgeName, check_available, make_judge
from acbins.sources.acronym import load_mesh, read_grasp_file
from acbins.sources.folder import list_grasp_files, object_id


@dataclass
class CheckReport:
    """Agreement per object and overall, and the objects that could not be checked."""

    agreement: Agreement
    failures: dict[str, str] = field(default_factory=dict)  # object id -> "path: reason"
    friction: float = 1.0
    judge: str = "oracle"
    # physics only: measure name -> {"spearman": rho, "n": grasps, "ours_median", "flex_median"}
    motion: dict[str, dict] = field(default_factory=dict)
    # physics only: grasps per reason, seconds, steps per grasp
    cost: dict[str, float] = field(default_factory=dict)
    reasons: dict[str, int] = field(default_factory=dict)
    # physics only: per object, grasps whose outcome is unknown (the simulation stayed
    # unstable): left out of the confusion counts, counted here instead
    unknown: dict[str, int] = field(default_factory=dict)
    # physics only: per object, the oracle's agreement on the same grasps (a baseline)
    oracle: dict[str, Confusion] = field(default_factory=dict)

    def as_dict(self) -> dict:
        out = {
            "judge": self.judge,
            "friction": self.friction,
            **self.agreement.as_dict(),
            "failures": dict(self.failures),
        }
        if self.judge == "physics":
            out.update(motion=self.motion, cost=self.cost, reasons=self.reasons,
                       unknown=dict(self.unknown),
                       oracle={k: c.as_dict() for k, c in self.oracle.items()})
        return out


def check_source(
    root: str | Path | Sequence[str | Path],
    *,
    friction: float = 1.0,
    limit: int | None = None,
    on_object: Callable[[str, bool], None] | None = None,
    judge: str = "oracle",
    max_grasps: int | None = None,
) -> CheckReport:
    """Label every grasp of every file under ``root/grasps`` with ``judge``
    (:func:`acbins.grasps.judges.make_judge`: ``"oracle"`` with cone ``friction``,
    ``"physics"`` with the file's own density and friction), on the scaled mesh in the
    object frame, and compare with
    the file's own success labels. ``max_grasps`` checks only each file's first K grasps.

    ``root`` may be several folders: their objects are checked together (one row each, and
    an overall row over all of them).

    A file or mesh that cannot be read is recorded in ``failures`` and the others go on; for
    the physics judge, grasps it refused (a pose that is not rigid, a hand starting inside the
    object) count as predicted failures, grasps whose outcome is unknown (the simulation
    stayed unstable, also at a smaller step) are left out of the agreement and counted in
    ``unknown``; all are counted per reason in ``reasons``, and the oracle's agreement on the
    same grasps is given per object in ``oracle``. ``on_object(id, ok)`` is called after each
    object.
    """
    check_available(judge)  # JudgeUnavailable, a ValueError
    physics = judge == JudgeName.physics
    roots = [root] if isinstance(root, (str, Path)) else list(root)
    files = [(r, f) for r in roots for f in list_grasp_files(r)][:limit]
    unknown: dict[str, int] = {}
    oracle: dict[str, Confusion] = {}
    per_object = {}
    failures: dict[str, str] = {}
    ours: dict[str, list[np.ndarray]] = {}
    flex: dict[str, list[np.ndarray]] = {}
    reasons: dict[str, int] = {}
    cost = {"sim_seconds": 0.0, "sim_cpu_seconds": 0.0, "decompose_seconds": 0.0, "grasps": 0,
            "steps_per_grasp": 0, "steps_run": 0, "reruns": 0}
    for root, path in files:
        oid = object_id(path)
        try:
            source = read_grasp_file(path, root=root)
            mesh = load_mesh(source)
            transforms = source.transforms[:max_grasps]
            reference = source.success[:max_grasps]
            verdict = make_judge(judge, mesh, friction=friction,
                                 object_info=source.object_info).judge(transforms)
            known = np.ones(len(transforms), bool)
            if physics:
                _physics(verdict, source, transforms, ours, flex, reasons, cost)
                known = np.asarray(getattr(verdict, "known", known), bool)
                unknown[oid] = int((~known).sum())
                oracle[oid] = confusion(make_judge(JudgeName.oracle, mesh, friction=friction)
                                        .judge(transforms).success, reference)
            predicted = np.asarray(verdict.success, bool)
            per_object[oid] = confusion(predicted[known], reference[known])
        except SourceError as err:
            failures[oid] = str(err)
        except Exception as err:  # one bad object must not stop the others
            failures[oid] = f"{path}: {type(err).__name__}: {err}"
        if on_object is not None:
            on_object(oid, oid not in failures)
    motion = _motion_agreement(ours, flex) if physics else {}
    if cost["grasps"]:
        cost["ms_per_grasp"] = 1000 * cost["sim_seconds"] / cost["grasps"]
        cost["cpu_ms_per_grasp"] = 1000 * cost["sim_cpu_seconds"] / cost["grasps"]
        cost["mean_steps_run"] = cost["steps_run"] / cost["grasps"]
    return CheckReport(Agreement(per_object), failures, friction, judge, motion,
                       cost if physics else {}, reasons, unknown, oracle)


def _physics(result, source, transforms, ours, flex, reasons, cost) -> None:
    """Tally the physics judge's ``result`` of one file: its reasons, costs and motion
    measures (beside the file's FleX ones); raise where the whole object failed."""
    if result.error:
        raise ValueError(f"{source.mesh_path}: {result.error}")
    for text, n in zip(*np.unique(result.reasons, return_counts=True), strict=True):
        reasons[str(text)] = reasons.get(str(text), 0) + int(n)
    cost["sim_seconds"] += result.sim_seconds
    cost["sim_cpu_seconds"] += getattr(result, "sim_cpu_seconds", 0.0)
    steps_run, rerun = getattr(result, "steps_run", None), getattr(result, "rerun", None)
    cost["steps_run"] += int(np.sum(steps_run)) if steps_run is not None else 0
    cost["reruns"] += int(np.sum(rerun)) if rerun is not None else 0
    cost["decompose_seconds"] += result.decompose_seconds
    cost["grasps"] += len(transforms)
    cost["steps_per_grasp"] = result.steps_per_grasp
    G = len(transforms)
    for name, values in result.qualities.items():
        ref = source.qualities.get(name)
        if name == "object_in_gripper" or ref is None or np.shape(ref)[:1] != (len(
                source.transforms),):
            continue
        ours.setdefault(name, []).append(np.asarray(values, float))
        flex.setdefault(name, []).append(np.asarray(ref, float)[:G])


def _motion_agreement(ours: dict, flex: dict) -> dict[str, dict]:
    """Spearman's rank correlation of each motion measure with FleX's, over all grasps that
    both simulated (finite in both)."""
    from scipy.stats import spearmanr

    out = {}
    for name in ours:
        a = np.concatenate(ours[name])
        b = np.concatenate(flex[name])
        ok = np.isfinite(a) & np.isfinite(b)
        rho = float(spearmanr(a[ok], b[ok]).statistic) if ok.sum() >= 3 else None
        out[name] = {
            "spearman": None if rho is None or not np.isfinite(rho) else rho,
            "n": int(ok.sum()),
            "ours_median": float(np.median(a[ok])) if ok.any() else None,
            "flex_median": float(np.median(b[ok])) if ok.any() else None,
        }
    return out
