"""The GoNet paper's simulation experiment on held-out objects (``acbins evaluate``).

For every chosen object (default: the ``test`` split, held out by object) and ``views`` of its
views, each method draws ``samples`` grasps for the view's partial cloud, in the view's camera
frame (OpenCV, metres). The evaluator run scores every sample. The **oracle**
(:class:`acbins.grasps.oracle.GraspOracle`, on the object's full mesh, in the object frame:
camera-frame samples are mapped back with ``camera_pose @ G_cam``) decides each sample's
success, the same oracle that labels the built-in data.

Methods, for every GoNet run (label: its bin resolution, e.g. ``y8p4``):

* ``gonet[R]/pca``: half the samples in the bin of +v2, half in that of -v2 (the observed
  cloud's second principal axis, :meth:`acbins.bins.BinSpec.pca_bins`);
* ``gonet[R]/random``: one bin drawn uniformly per view;
* ``gonet[R]/topdown``: the bin of gravity in the camera frame. Built-in and Acronym objects
  stand on their +z, so gravity is ``(0, 0, -1)`` in the object frame and
  ``R_c^T (0, 0, -1)`` in the camera frame (``R_c`` the rotation of ``camera_pose``);
* ``gonet[R]/topdown+pca``: a third of the samples in the top-down bin, the rest split over
  the two PCA bins (our reading of "top-down and PCA bins": the union of both selections);
* ``graspnet[R]/S``: the unconstrained GraspNet's samples filtered to the bins GoNet ``R`` was
  asked with strategy ``S`` (the same bins, the same view);
* ``graspnet``: GraspNet unconstrained: every sample kept, every successful ground-truth grasp
  of the view a coverage target.

A GoNet sample is kept when it lands in the bin asked of it; a filtered GraspNet sample when it
lands in any bin GoNet was asked. Coverage targets are the view's successful ground-truth
grasps (the store's, in the camera frame) in the 16 x 8 ground-truth bins that overlap an asked
bin (:func:`acbins.model.grasp_metrics.coverage_targets`). Top-k success uses a seeded subset of
``topk_samples`` of the samples (i.i.d. draws, so a subset is a smaller draw), then the ``topk``
best-scored kept ones.

Issue 13 adds, each optional: the non-learned baselines ``bin-mean[R]/S`` and
``geometric[R]/S`` (:mod:`acbins.evaluate.baselines`; once per resolution, under its first
run's label, asked the same bins as that ``gonet[R]/S``, kept when they land in them),
refinement of every method's kept samples by the evaluator (:mod:`acbins.evaluate.refine`;
rows ``...+refine``; a refined sample that leaves its asked bin(s) is dropped), and the judge
(:mod:`acbins.evaluate.judges`: ``oracle``, ``physics``, or ``both``: the physics judge also
judges every trial's top-k grasps, ``topk_success_physics``). With ``judge_subset`` N the
judge decides, per trial, only the first N kept samples in draw order and the top-k grasps
(:mod:`acbins.evaluate.subset`, the same rule for every method); success, the AUC's precision,
success-coverage and the success yield come from those (``trial_metrics`` of
:mod:`acbins.evaluate.aggregate`, ``trial_budget`` of :mod:`acbins.evaluate.budget`), and each
row records how many were ``judged``.

Metrics are computed per trial (object, view, method), averaged over an object's views, then
over objects (coverage over the trials that have targets). Everything is seeded by what it is
(issue 25): a run's samples by ``(seed, run id, object id, view, strategy)``, the run id a
digest of its weights (:func:`acbins.evaluate.methods.run_id`); the bins asked of a view by
``(seed, resolution, object id, view, strategy)``, the same for every run of that resolution;
the evaluator's cloud by ``(seed, object id, view)``. So the numbers of a run depend neither on
the order of the objects nor on the order or subset of the runs given; scores are rounded
(:data:`acbins.evaluate.methods.SCORE_DECIMALS`) and ties broken by draw order. Each trial also
carries its equal-budget record (:mod:`acbins.evaluate.budget`); with ``graspnet_draws`` above
``samples`` GraspNet draws more, its filtered rows' budget records use every draw and the
paper's rows the first ``samples``.

With ``workers > 1`` the objects are spread over that many *spawned* processes, one task per
object; each returns its trials, its contributions to the averaged curves and bin counts, and
why it was skipped, if it was. The driver merges them in object order with the same code as
the one-process path, so trials, summary, curves and bins are identical to ``workers=1``.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import torch

from acbins import se3
from acbins.evaluate import budget as Bu
from acbins.evaluate.aggregate import Accumulator, aggregate, trial_metrics
from acbins.evaluate.baselines import BinMeans, bin_mean_grasps, fit_bin_means, geometric_grasps
from acbins.evaluate.claims import SEED_FREE, seed_groups, seed_key
from acbins.evaluate.judges import Judges, check_judge, make_judges
from acbins.evaluate.methods import (
    STRATEGIES,
    graspnet_suffixes,
    gravity_in_camera,
    method_bins,
    method_names,
    run_id,
    run_labels,
    scores_of,
)
from acbins.evaluate.refine import METHODS as REFINE_METHODS
from acbins.evaluate.refine import refine_poses
from acbins.evaluate.samples import TrialSamples
from acbins.evaluate.subset import judged_subset
from acbins.model import checkpoint
from acbins.model import grasp_metrics as M
from acbins.model.cvae import GraspCVAE
from acbins.model.evaluator import GraspEvaluator
from acbins.model.sample import LoadedRun, load_run, sample_grasps
from acbins.progress import Progress
from acbins.seeds import Stream, rng_for, seed_for
from acbins.store.meshes import MeshLookup
from acbins.store.reader import Store, open_store

MIN_POINTS = 16  # a view needs this many points for PCA and the networks to mean anything

@dataclass(frozen=True)
class EvalConfig:
    """Settings of one evaluation (lengths in metres, angles in degrees)."""

    store: str
    gonet: tuple[str, ...]
    graspnet: str
    evaluator: str
    objects: str = "test"  # a split name, "all", or comma-separated object ids / indices
    views: int = 10
    samples: int = 1000
    topk_samples: int = M.TOP_K_SAMPLES
    topk: int = M.TOP_K
    seed: int = 0
    device: str = "cpu"
    max_distance: float = M.MAX_DISTANCE
    max_angle_deg: float = M.MAX_ANGLE_DEG
    workers: int = 1  # processes over objects; 0 = one per usable core
    baselines: bool = True  # the non-learned baselines (acbins.evaluate.baselines)
    judge: str = "oracle"  # oracle | physics | both (acbins.evaluate.judges)
    # kept samples per trial whose success the (primary) judge decides: the first N in draw
    # order, plus the top-k (acbins.evaluate.subset); None: every kept sample
    judge_subset: int | None = None
    refine_steps: int = 0  # evaluator refinement steps of every kept sample (0: none)
    refine: str = "gradient"  # gradient | metropolis (acbins.evaluate.refine)
    graspnet_seeds: tuple[str, ...] = ()  # more GraspNet runs (other training seeds): #2, #3...
    save_samples: bool = False  # keep every trial's samples (acbins.evaluate.samples)
    # bin selections to evaluate (a subset of methods.STRATEGIES keeps a run small)
    strategies: tuple[str, ...] = STRATEGIES
    # draws of each GraspNet run per view (0: ``samples``); the paper's rows use the first
    # ``samples`` of them, the equal-budget curves of the filtered rows all of them
    graspnet_draws: int = 0
    # training settings allowed to differ between runs pooled as seeds of one model (the user
    # says they do not make another model, e.g. "epochs" for runs stopped at the same step
    # count by another rule); besides acbins.evaluate.claims.SEED_FREE
    pool_ignore: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["gonet"] = list(self.gonet)
        d["graspnet_seeds"] = list(self.graspnet_seeds)
        d["pool_ignore"] = list(self.pool_ignore)
        d["strategies"] = list(self.strategies)
        return d


@dataclass
class EvalResult:
    """What :func:`run_evaluation` measured: per-trial rows, per-method summaries (averaged
    per object, then over objects), averaged success-coverage curves on :data:`THRESHOLDS`,
    per-bin counts on the 16 x 8 ground-truth bins, and the objects left out with why."""

    config: dict[str, Any]
    runs: dict[str, Any]
    methods: list[str]
    trials: list[dict[str, Any]] = field(default_factory=list)
    summary: dict[str, dict[str, float]] = field(default_factory=dict)
    per_object: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    curves: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    bins: dict[str, dict[str, list[list[int]]]] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    objects: list[str] = field(default_factory=list)
    # issue 25: per method the equal-budget curves (acbins.evaluate.budget.method_curves), every
    # evaluated object's category, and what the test objects are held out by ("objects", or
    # "categories" when no test category is in the train split)
    budget: dict[str, dict[str, Any]] = field(default_factory=dict)
    categories: dict[str, str] = field(default_factory=dict)
    heldout: str = "objects"
    # with save_samples: (object id, its trials' samples) in object order; not in as_dict
    samples: list[tuple[str, list[TrialSamples]]] = field(default_factory=list, repr=False)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(replace(self, samples=[]))
        del d["samples"]
        return d


def select_objects(store: Store, which: str) -> list[int]:
    """Done objects to evaluate: a split name (``test``, ``train``), ``all``, or a comma list of
    object ids or indices."""
    done = store.done
    table = store.objects
    if which == "all":
        return [int(i) for i in np.flatnonzero(done)]
    if "," in which or which.isdigit() or which in set(table.id.tolist()):
        out = []
        for part in (p.strip() for p in which.split(",") if p.strip()):
            i = int(part) if part.isdigit() else table.index(part)
            if not done[i]:
                raise ValueError(f"object {part} is not done in {store.path}")
            out.append(i)
        return out
    sel = np.flatnonzero(done & (table.split == which))
    if len(sel) == 0:
        raise ValueError(f"{store.path}: no done object in the {which!r} split")
    return [int(i) for i in sel]


def select_views(n_points: np.ndarray, views: int, seed: int, index: int) -> np.ndarray:
    """Up to ``views`` view indices (sorted) among those with at least :data:`MIN_POINTS`
    points, drawn with the seed of ``(seed, index)``."""
    ok = np.flatnonzero(np.asarray(n_points) >= MIN_POINTS)
    if len(ok) <= views:
        return ok
    rng = np.random.default_rng(seed_for(Stream.EVAL_VIEWS, seed, index))
    return np.sort(rng.choice(ok, views, replace=False))


# --- the runner -------------------------------------------------------------------------------
def resolve_workers(workers: int, n_objects: int) -> int:
    """Processes to use: ``workers`` (0 = one per core this process may run on), never more
    than there are objects, at least 1."""
    if workers < 0:
        raise ValueError(f"workers must be >= 0 (0 = one per core), got {workers}")
    if workers == 0:
        try:
            workers = len(os.sched_getaffinity(0))  # honours taskset / cgroup CPU sets
        except AttributeError:  # not on Linux
            workers = os.cpu_count() or 1
    return max(1, min(workers, n_objects))


@dataclass
class _Runs:
    """The loaded, checked runs of an evaluation and the GoNet runs' labels."""

    gonets: list[LoadedRun]
    labels: list[str]
    graspnet: LoadedRun
    evaluator: LoadedRun
    graspnet_seeds: list[LoadedRun] = field(default_factory=list)

    def identities(self) -> dict[str, Any]:
        """Every run's identity for the report: checkpoint, run id (a digest of its weights,
        what its sample stream is keyed by) and training seed (what pairs runs across
        models: seed s of one model shares its training objects with seed s of another)."""
        def one(r: LoadedRun) -> dict[str, Any]:
            return {"checkpoint": str(r.checkpoint), "run_id": run_id(r),
                    "train_seed": _train_config(r).get("seed")}  # fmt: skip

        gn = [self.graspnet, *self.graspnet_seeds]
        return {
            "gonet": {lab: one(r) for lab, r in zip(self.labels, self.gonets, strict=True)},
            "graspnet": {f"graspnet{sfx}": one(r)
                         for sfx, r in zip(graspnet_suffixes(len(gn)), gn, strict=True)},
            "evaluator": one(self.evaluator),
        }  # fmt: skip


def _train_config(run: LoadedRun) -> dict[str, Any]:
    """The training settings recorded in a run's checkpoint (empty for older runs)."""
    return dict(checkpoint.load(run.checkpoint).meta.get("train_config") or {})


def _load_runs(cfg: EvalConfig) -> _Runs:
    gonets = [load_run(p, cfg.device) for p in cfg.gonet]
    for r in gonets:
        if not (isinstance(r.model, GraspCVAE) and r.model.spec is not None):
            raise ValueError(f"{r.checkpoint} is not a GoNet run")
    graspnets = [load_run(p, cfg.device) for p in (cfg.graspnet, *cfg.graspnet_seeds)]
    for graspnet in graspnets:
        if not (isinstance(graspnet.model, GraspCVAE) and graspnet.model.spec is None):
            raise ValueError(f"{graspnet.checkpoint} is not a GraspNet (unconstrained) run")
    graspnet = graspnets[0]
    configs = [_train_config(r) for r in graspnets]
    keys = {seed_key(c, cfg.pool_ignore) for c in configs}
    if len(keys) > 1:
        free = {*SEED_FREE, *cfg.pool_ignore}
        differ = sorted(k for k in set().union(*configs) - free
                        if len({repr(c.get(k)) for c in configs}) > 1)  # fmt: skip
        raise ValueError(
            "the --graspnet runs are pooled as training seeds of one model, but their training "
            f"settings differ in more than the seed ({', '.join(differ)}; --pool-ignore KEY "
            "pools them anyway): " + ", ".join(str(r.checkpoint) for r in graspnets)
        )
    evaluator = load_run(cfg.evaluator, cfg.device)
    if not isinstance(evaluator.model, GraspEvaluator):
        raise ValueError(f"{evaluator.checkpoint} is not an evaluator run")
    return _Runs(gonets, run_labels(gonets), graspnet, evaluator, graspnets[1:])


@dataclass
class _ObjectOutcome:
    """One object's share of an evaluation, as a worker sends it back: its trial rows, its
    curves (one per trial, in trial order), its per-bin counts summed per method, and why it
    was skipped (None when evaluated)."""

    oid: str
    skipped: str | None = None
    trials: list[dict[str, Any]] = field(default_factory=list)
    curves: list[tuple[str, np.ndarray, np.ndarray]] = field(default_factory=list)
    bins: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    samples: list[TrialSamples] = field(default_factory=list)  # one per trial, with save_samples


def _merge(result: EvalResult, acc: Accumulator, out: _ObjectOutcome) -> None:
    """Add one object's outcome to the result; called in object order on every path."""
    if out.skipped is not None:
        result.skipped[out.oid] = out.skipped
        return
    result.objects.append(out.oid)
    if out.samples:  # trial k of the object is the k-th row it adds to the report
        for k, s in enumerate(out.samples):
            s.trial = len(result.trials) + k
        result.samples.append((out.oid, out.samples))
    result.trials.extend(out.trials)
    for m, precision, coverage in out.curves:
        acc.add_curve(m, precision, coverage)
    for m, (n, k) in out.bins.items():
        acc.add_bins(m, n, k)


def run_evaluation(
    cfg: EvalConfig,
    *,
    mesh_lookup: MeshLookup | None = None,
    progress: Progress | None = None,
) -> EvalResult:
    """Evaluate every method of ``cfg`` on its objects (see the module docstring).

    ``mesh_lookup(index)`` gives an object's mesh in the object frame (default
    :meth:`acbins.store.reader.Store.mesh`, through the store's source folder); an object
    without one is skipped and listed in ``skipped``. ``progress(done, total, object_id)`` is
    called after each object, in the order objects finish.

    ``cfg.workers`` other than 1 evaluates objects in spawned processes (0: one per core).
    Those processes find meshes with the default lookup only (a lookup function need not
    survive pickling), so a custom ``mesh_lookup`` with ``workers != 1`` raises ValueError.
    A script that calls this with workers needs the ``if __name__ == "__main__":`` guard
    (spawned processes import the main module)."""
    if not cfg.gonet:
        raise ValueError("evaluate needs at least one --gonet run")
    if mesh_lookup is not None and cfg.workers != 1:
        raise ValueError(
            f"a custom mesh_lookup runs in this process only: use workers=1, not {cfg.workers}"
            " (worker processes find meshes through the store's source folder)"
        )
    store = open_store(cfg.store)
    lookup = mesh_lookup or store.mesh
    runs = _load_runs(cfg)  # in the driver too: bad runs fail before any process starts
    check_judge(cfg.judge)
    if cfg.refine not in REFINE_METHODS:
        raise ValueError(f"--refine must be one of {', '.join(REFINE_METHODS)}: {cfg.refine!r}")
    bad = [s for s in cfg.strategies if s not in STRATEGIES]
    if bad or not cfg.strategies:
        raise ValueError(f"strategies must be among {', '.join(STRATEGIES)}: "
                         f"{list(cfg.strategies)}")  # fmt: skip
    if cfg.judge_subset is not None and cfg.judge_subset < 1:
        raise ValueError(f"judge_subset must be at least 1 (or None: every kept sample), got "
                         f"{cfg.judge_subset}")  # fmt: skip
    if cfg.graspnet_draws and cfg.graspnet_draws < cfg.samples:
        raise ValueError(f"graspnet_draws ({cfg.graspnet_draws}) must be 0 or at least "
                         f"samples ({cfg.samples}): the paper's rows use its first draws")
    suffixes = graspnet_suffixes(1 + len(cfg.graspnet_seeds))
    methods = method_names(runs.labels, cfg.baselines, cfg.refine_steps > 0, suffixes,
                           cfg.strategies)  # fmt: skip
    means = _fit_means(cfg, store, runs)
    result = EvalResult(
        config=cfg.as_dict(),
        runs={
            "gonet": {
                lab: str(r.checkpoint) for lab, r in zip(runs.labels, runs.gonets, strict=True)
            },
            "graspnet": str(runs.graspnet.checkpoint),
            "graspnet_seeds": [str(r.checkpoint) for r in runs.graspnet_seeds],
            "seed_groups": seed_groups(runs.labels, [_train_config(r) for r in runs.gonets],
                                       cfg.pool_ignore),
            "evaluator": str(runs.evaluator.checkpoint),
            "ids": runs.identities(),
        },
        methods=methods,
    )
    acc = Accumulator(methods)
    indices = select_objects(store, cfg.objects)
    result.categories = {str(store.objects.id[i]): str(store.objects.category[i]) for i in indices}
    result.heldout = heldout_kind(store, indices)
    workers = resolve_workers(cfg.workers, len(indices))
    if workers == 1:
        ctx = _Context(cfg, runs.gonets, runs.labels, runs.graspnet, runs.evaluator, means,
                       runs.graspnet_seeds)  # fmt: skip
        for done, i in enumerate(indices, 1):
            out = _object_outcome(ctx, store, i, lookup)
            _merge(result, acc, out)
            if progress is not None:
                progress(done, len(indices), out.oid)
    else:
        del runs  # the workers load their own copies
        merge = lambda out: _merge(result, acc, out)  # noqa: E731
        _run_parallel(cfg, indices, workers, merge, progress, means)
    result.summary, result.per_object = aggregate(result.trials, methods)
    result.curves, result.bins = acc.curves(), acc.bins()
    result.budget = Bu.method_curves(result.trials, methods)
    return result


def heldout_kind(store: Store, indices: Sequence[int]) -> str:
    """``"categories"`` when none of the evaluated objects' categories is in the store's train
    split (a split by category: the category is the unit claims generalise over), else
    ``"objects"``."""
    table = store.objects
    train = set(table.category[table.split == "train"].tolist())
    mine = {str(table.category[i]) for i in indices}
    return "categories" if train and not (mine & train) else "objects"


def _fit_means(cfg: EvalConfig, store: Store, runs: _Runs) -> dict[str, BinMeans]:
    """The per-bin mean grasps of every GoNet resolution, fitted once on the train split,
    keyed by the label of the resolution's first run (the labels the baselines run under)."""
    if not cfg.baselines:
        return {}
    out: dict[str, BinMeans] = {}
    for lab, run in zip(runs.labels, runs.gonets, strict=True):
        # once per resolution, under its first run's label (the baselines do not depend on
        # the GoNet run; more runs of one resolution would only repeat them)
        if not any(m.spec == run.spec for m in out.values()):
            out[lab] = fit_bin_means(store, run.spec, seed=cfg.seed)
    return out


def _run_parallel(
    cfg: EvalConfig,
    indices: Sequence[int],
    workers: int,
    merge: Callable[[_ObjectOutcome], None],
    progress: Progress | None,
    means: dict[str, BinMeans] | None = None,
) -> None:
    """Evaluate ``indices`` in ``workers`` spawned processes, one task per object; outcomes
    are merged in object order (a finished object waits for those before it) and progress is
    reported as objects finish. A worker's error is raised here, the other tasks cancelled."""
    # spawn, not fork: torch and zarr's threads do not survive a fork safely
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_init_worker,
        initargs=(cfg, means or {}),
    )
    try:
        futures: dict[Future[_ObjectOutcome], int] = {
            pool.submit(_worker_object, i): pos for pos, i in enumerate(indices)
        }
        ready: dict[int, _ObjectOutcome] = {}
        pending, next_pos, done = set(futures), 0, 0
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            # completion order within one wake-up is arbitrary: report in object order
            for fut in sorted(finished, key=futures.__getitem__):
                out = fut.result()
                ready[futures[fut]] = out
                done += 1
                if progress is not None:
                    progress(done, len(indices), out.oid)
            while next_pos in ready:
                merge(ready.pop(next_pos))
                next_pos += 1
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


@dataclass
class _Context:
    """What every view of one evaluation needs."""

    cfg: EvalConfig
    gonets: Sequence[LoadedRun]
    labels: Sequence[str]
    graspnet: LoadedRun
    evaluator: LoadedRun
    means: dict[str, BinMeans] = field(default_factory=dict)  # per GoNet label
    graspnet_seeds: Sequence[LoadedRun] = ()

    def __post_init__(self) -> None:
        # what every run's sample stream is keyed by (acbins.evaluate.methods.run_id)
        self.gonet_ids = [run_id(r) for r in self.gonets]
        self.graspnet_ids = [run_id(r) for r in (self.graspnet, *self.graspnet_seeds)]


# --- worker processes -------------------------------------------------------------------------
_WORKER: tuple[_Context, Store] | None = None  # set once per worker process by _init_worker


def _init_worker(cfg: EvalConfig, means: dict[str, BinMeans] | None = None) -> None:
    """Per worker process: one thread for torch (the processes are the parallelism), the
    store opened and the runs loaded once for all the objects it gets."""
    global _WORKER
    torch.set_num_threads(1)
    runs = _load_runs(cfg)
    ctx = _Context(cfg, runs.gonets, runs.labels, runs.graspnet, runs.evaluator, means or {},
                   runs.graspnet_seeds)  # fmt: skip
    _WORKER = (ctx, open_store(cfg.store))


def _worker_object(i: int) -> _ObjectOutcome:
    """One task: object ``i`` with the default mesh lookup."""
    if _WORKER is None:
        raise RuntimeError("_worker_object runs only in a process set up by _init_worker")
    ctx, store = _WORKER
    return _object_outcome(ctx, store, i, store.mesh)


# --- one object -------------------------------------------------------------------------------
def _object_outcome(ctx: _Context, store: Store, i: int, lookup: MeshLookup) -> _ObjectOutcome:
    oid = str(store.objects.id[i])
    mesh = lookup(i)
    if mesh is None:
        return _ObjectOutcome(oid, skipped="mesh not reachable through the store's source folder")
    cfg = ctx.cfg
    views = store.views(i)
    chosen = select_views(views.n_points, cfg.views, cfg.seed, i)
    if len(chosen) == 0:
        return _ObjectOutcome(oid, skipped=f"no view with at least {MIN_POINTS} points")
    out = _ObjectOutcome(oid)
    # the grasp file's properties belong to the store's own mesh, not to a lookup's stand-in
    info = store.object_info(i) if cfg.judge != "oracle" and lookup == store.mesh else None
    judges = make_judges(cfg.judge, mesh, object_info=info)
    ok_grasps = np.asarray(store.grasps(i).success, dtype=bool)
    for v in chosen.tolist():
        cam = np.asarray(views.camera_pose[v], dtype=np.float64)
        points = np.asarray(views.points[v][: int(views.n_points[v])], dtype=np.float64)
        gt = se3.pose_from_7(np.asarray(views.grasps7[v], dtype=np.float64))[ok_grasps]
        _evaluate_view(ctx, out, judges, i, oid, v, cam, points, gt)
    return out


def _evaluate_view(
    ctx: _Context,
    out: _ObjectOutcome,
    judges: Judges,
    i: int,
    oid: str,
    v: int,
    cam: np.ndarray,
    points: np.ndarray,
    gt: np.ndarray,
) -> None:
    """Every method on one view, recorded into ``out``: ``cam`` its camera pose, ``points`` its
    cloud and ``gt`` its successful ground-truth grasps (camera frame).

    Every draw is keyed by what it is, never by a position in a list (issue 25): a run's
    samples by its run id (:func:`acbins.evaluate.methods.run_id`), the object id, the view
    and the strategy; the bins asked of a view by the resolution, the object, the view and the
    strategy (so every run of one resolution is asked the same bins, and GraspNet filtered to
    them is one row per GraspNet run and resolution); the evaluator's resampled cloud by the
    view alone (identical samples get identical scores whichever method drew them)."""
    cfg = ctx.cfg
    n = cfg.samples
    n_g = max(n, cfg.graspnet_draws)
    gravity = gravity_in_camera(cam)
    score_seed = seed_for(Stream.EVAL_SCORES, cfg.seed, oid, v)
    sub = np.random.default_rng(seed_for(Stream.EVAL_TOPK, cfg.seed, i, v)).choice(
        n, min(n, cfg.topk_samples), replace=False
    )
    in_sub = np.zeros(n, dtype=bool)
    in_sub[sub] = True

    def record(method: str, samples, kept, success, scores, targets, asked,
               per_sample=None, stream=None, judged=None, need=None) -> None:  # fmt: skip
        """One trial; ``stream`` (poses, kept, success, judged of every draw, in draw order)
        feeds the equal-budget record when the method drew more than the paper's rows use or
        in another order. ``judged``: the trial's judged subset (sample order; default every
        kept sample); ``need``: what the judge decided (the subset and the top-k)."""
        judged = kept if judged is None else judged
        row, curve = trial_metrics(
            targets, samples, kept, success, scores, sub, cfg.topk,
            cfg.max_distance, cfg.max_angle_deg, judged,
        )  # fmt: skip
        row["topk_success_physics"] = _topk_physics(judges, cam, samples, kept & in_sub, scores,
                                                    cfg.topk)  # fmt: skip
        st_poses, st_kept, st_ok, st_judged = stream or (samples, kept, success, judged)
        bud = Bu.trial_budget(targets, st_poses, st_kept, st_ok, cfg.max_distance,
                              cfg.max_angle_deg, judged=st_judged)  # fmt: skip
        row.update({k: bud[k] for k in Bu.SCALARS})
        row["budget"] = bud
        row.update(method=method, object=oid, index=i, view=v, asked=asked)
        out.trials.append(row)
        out.curves.append((method, curve["precision"], curve["coverage"]))
        j = np.asarray(judged, dtype=bool) & np.asarray(kept, dtype=bool)
        nb, sb = M.per_bin_counts(samples[j], success[j])
        if method in out.bins:
            nb, sb = out.bins[method][0] + nb, out.bins[method][1] + sb
        out.bins[method] = (nb, sb)
        if cfg.save_samples:
            seen = np.asarray(kept if need is None else need, dtype=bool)
            out.samples.append(TrialSamples.of(method, i, v, samples, kept, success, scores,
                                               asked, per_sample, judged=seen))  # fmt: skip

    def verdicts(poses_cam: np.ndarray, mask: np.ndarray) -> np.ndarray:
        # the judges work in the object frame: G_obj = camera_pose @ G_cam
        out = np.zeros(len(poses_cam), dtype=bool)
        if mask.any():
            out[mask] = judges.primary(cam @ poses_cam[mask])
        return out

    def topk_of(scores: np.ndarray, kept: np.ndarray) -> np.ndarray:
        """``(M,)`` bool: the trial's top-k grasps (judged whatever the subset)."""
        m = np.zeros(len(scores), dtype=bool)
        m[M.topk_indices(scores, cfg.topk, kept & in_sub)] = True
        return m

    def to_judge(kept: np.ndarray, scores: np.ndarray, order=None):
        """The trial's judged subset and what the judge must decide (it and the top-k)."""
        judged = judged_subset(kept, cfg.judge_subset, order)
        return judged, judged | topk_of(scores, kept)

    def scored(poses: np.ndarray, kept: np.ndarray) -> np.ndarray:
        # only kept samples enter the curve and top-k: score those alone
        scores = np.full(len(poses), np.nan)
        if kept.any():
            scores[kept] = scores_of(ctx.evaluator, points, poses[kept], score_seed)
        return scores

    def refined(poses: np.ndarray, kept: np.ndarray, seed: int) -> np.ndarray:
        r = poses.copy()
        if kept.any():
            r[kept] = refine_poses(ctx.evaluator, points, poses[kept], cfg.refine_steps,
                                   cfg.refine, seed)  # fmt: skip
        return r

    def constrained(method, spec, poses, asked, targets, uniq, seed) -> None:
        """A method asked bin ``asked[j]`` of sample ``j``: kept when it lands there."""
        kept = spec.flat(spec.label_poses(poses)) == asked
        o = Bu.draw_order(asked)  # budget prefixes: interleaved across the asked bins
        sc = scored(poses, kept)
        judged, need = to_judge(kept, sc, o)
        ok = verdicts(poses, need)
        record(method, poses, kept, ok, sc, targets, uniq, asked,
               stream=(poses[o], kept[o], ok[o], judged[o]), judged=judged,
               need=need)  # fmt: skip
        if refine:
            r = refined(poses, kept, seed)
            kept_r = kept & (spec.flat(spec.label_poses(r)) == asked)
            sc_r = scored(r, kept_r)
            judged_r, need_r = to_judge(kept_r, sc_r, o)
            ok_r = verdicts(r, need_r)
            record(f"{method}+refine", r, kept_r, ok_r, sc_r, targets, uniq, asked,
                   stream=(r[o], kept_r[o], ok_r[o], judged_r[o]), judged=judged_r,
                   need=need_r)  # fmt: skip

    refine = cfg.refine_steps > 0
    every = np.ones(n, dtype=bool)
    # each GraspNet run once per view (n_g draws; the paper's rows use the first n), reused by
    # every filtered variant; each draw judged once, when a row first needs its verdict
    gruns = [ctx.graspnet, *ctx.graspnet_seeds]
    gn = []
    for suffix, grun, rid in zip(graspnet_suffixes(len(gruns)), gruns, ctx.graspnet_ids,
                                 strict=True):  # fmt: skip
        gseed = seed_for(Stream.EVAL_GRASPNET, cfg.seed, rid, oid, v)
        g_all = sample_grasps(grun, points, np.zeros(n_g, dtype=np.int64), seed=gseed)["poses"]
        g = g_all[:n]
        g_scores = scores_of(ctx.evaluator, points, g, score_seed)
        x = {"sfx": suffix, "g": g, "scores": g_scores, "all": _Verdicts(g_all, verdicts)}
        judged, need = to_judge(every, g_scores)
        x["all"].need(np.r_[need, np.zeros(n_g - n, dtype=bool)])
        record(f"graspnet{suffix}", g, every, x["all"].success[:n].copy(), g_scores, gt, [],
               judged=judged, need=need)  # fmt: skip
        if refine:
            x["r"] = refined(g, every, gseed)
            x["r_scores"] = scores_of(ctx.evaluator, points, x["r"], score_seed)
            x["r_v"] = _Verdicts(x["r"], verdicts)
            judged, need = to_judge(every, x["r_scores"])
            record(f"graspnet{suffix}+refine", x["r"], every, x["r_v"].need(need).copy(),
                   x["r_scores"], gt, [], judged=judged, need=need)  # fmt: skip
        gn.append(x)

    for run, lab, rid in zip(ctx.gonets, ctx.labels, ctx.gonet_ids, strict=True):
        spec = run.spec
        first = "#" not in lab  # the first run of its resolution: filtered GraspNet, baselines
        if first:
            for x in gn:
                x["flat_all"] = spec.flat(spec.label_poses(x["all"].poses))
                x["r_flat"] = spec.flat(spec.label_poses(x["r"])) if refine else None
        for strategy in cfg.strategies:
            seed = seed_for(Stream.EVAL_GONET, cfg.seed, rid, oid, v, strategy)
            bins_rng = rng_for(Stream.EVAL_BINS, cfg.seed, spec.name, oid, v, strategy)
            asked = method_bins(spec, points, strategy, n, gravity, bins_rng)
            res = sample_grasps(run, points, asked, seed=seed)
            uniq = np.unique(asked)
            targets = gt[M.coverage_targets(gt, uniq, spec)]
            constrained(f"gonet[{lab}]/{strategy}", spec, res["poses"], asked, targets,
                        uniq.tolist(), seed)  # fmt: skip
            if not first:
                continue
            for x in gn:
                kept_all = M.in_asked_bins(x["flat_all"], uniq)
                g_kept = kept_all[:n]
                # the subset of the whole stream (its first N kept draws); the paper's row
                # reads its first n draws, whose judged ones are the same rule's
                judged_all = judged_subset(kept_all, cfg.judge_subset)
                need_all = judged_all.copy()
                need_all[:n] |= topk_of(x["scores"], g_kept)
                ok_all = x["all"].need(need_all).copy()
                stream = (x["all"].poses, kept_all, ok_all, judged_all)
                record(f"graspnet{x['sfx']}[{lab}]/{strategy}", x["g"], g_kept, ok_all[:n],
                       x["scores"], targets, uniq.tolist(), stream=stream,
                       judged=judged_all[:n], need=need_all[:n])  # fmt: skip
                if refine:
                    gr_kept = g_kept & M.in_asked_bins(x["r_flat"], uniq)
                    judged, need = to_judge(gr_kept, x["r_scores"])
                    record(f"graspnet{x['sfx']}[{lab}]/{strategy}+refine", x["r"], gr_kept,
                           x["r_v"].need(need).copy(), x["r_scores"], targets, uniq.tolist(),
                           judged=judged, need=need)  # fmt: skip
            if lab in ctx.means:
                constrained(f"bin-mean[{lab}]/{strategy}", spec,
                            bin_mean_grasps(ctx.means[lab], points, asked), asked, targets,
                            uniq.tolist(), seed)  # fmt: skip
                rng = rng_for(Stream.EVAL_BASELINE, cfg.seed, spec.name, oid, v, strategy)
                constrained(f"geometric[{lab}]/{strategy}", spec,
                            geometric_grasps(spec, points, asked, rng), asked, targets,
                            uniq.tolist(), seed)  # fmt: skip


class _Verdicts:
    """One set of samples' verdicts, each sample judged once, when a row first needs it:
    ``poses (M, 4, 4)`` camera frame; ``judge(poses, mask)`` the view's judging function."""

    def __init__(self, poses: np.ndarray, judge: Callable[[np.ndarray, np.ndarray], np.ndarray]
                 ) -> None:  # fmt: skip
        self.poses, self.judge = poses, judge
        self.judged = np.zeros(len(poses), dtype=bool)
        self.success = np.zeros(len(poses), dtype=bool)

    def need(self, mask: np.ndarray) -> np.ndarray:
        """Judge the samples of ``mask`` not judged yet; the success array (valid where
        judged)."""
        todo = np.asarray(mask, dtype=bool) & ~self.judged
        if todo.any():
            self.success[todo] = self.judge(self.poses, todo)[todo]
            self.judged |= todo
        return self.success


def _topk_physics(judges: Judges, cam: np.ndarray, poses: np.ndarray, candidates: np.ndarray,
                  scores: np.ndarray, topk: int) -> float:  # fmt: skip
    """Success of the trial's top-k grasps (the ``topk`` best-scored ``candidates``) by the
    second judge (``--judge both``); NaN without one, 0.0 for a trial that keeps nothing."""
    if judges.topk is None:
        return float("nan")
    best = M.topk_indices(scores, topk, candidates)
    if len(best) == 0:
        return 0.0
    return float(np.mean(judges.topk(cam @ poses[best])))


__all__ = [
    "MIN_POINTS",
    "EvalConfig",
    "EvalResult",
    "resolve_workers",
    "run_evaluation",
    "select_objects",
    "select_views",
]
