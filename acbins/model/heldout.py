"""The held-out sampling monitor of training: coverage, success and success-coverage AUC of a
CVAE on a fixed small set of held-out views, success judged by the oracle (a few seconds).

Built once per run (:class:`HeldOutSampling`): ``views`` held-out views (one per test object
first, seeded by the run's seed), their clouds, successful ground-truth grasps (camera frame)
and the objects' oracles. Each call samples ``samples`` grasps per view from the model as
``acbins evaluate`` does (:func:`acbins.model.sample.sample_grasps`: the cloud resampled and
centred, grasps shifted back into the camera frame): GoNet asks the PCA bins (+v2 / -v2, half
each) and keeps the samples that land in them, its coverage targets the ground truth in the 16 x
8 bins overlapping the asked ones; GraspNet keeps every sample and targets all the ground truth.
Coverage: 2 cm and 10 degrees (GoNet's). The AUC ranks samples by an evaluator run when one is
given; without one every sample scores the same, and the AUC reported is success x coverage (the
area under the curve a ranking that carries no information traces on average: ``auc_scores``
says which). Numbers are the means over the views. Used as the trainer's ``sample_monitor``
(``acbins train`` builds it), so ``best.pt`` can be chosen by it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from acbins import se3
from acbins.bins import DEFAULT_BINS, BinSpec
from acbins.grasps.oracle import GraspOracle
from acbins.model import grasp_metrics as M
from acbins.model.cvae import GraspCVAE, ModelConfig
from acbins.model.sample import LoadedRun, choose_bins, sample_grasps, score_grasps
from acbins.seeds import Stream, rng_for, seed_for
from acbins.store.meshes import MeshLookup
from acbins.store.reader import Store

MIN_POINTS = 16


class HeldOutSampling:
    """A callable ``model -> {coverage, success, auc, in_bin, views}`` (see the module doc)."""

    def __init__(
        self,
        store: Store,
        spec: BinSpec | None,
        *,
        views: int = 8,
        samples: int = 64,
        seed: int = 0,
        split: str = "test",
        objects: np.ndarray | None = None,
        evaluator: LoadedRun | None = None,
        mesh_lookup: MeshLookup | None = None,
    ) -> None:
        self.spec, self.samples, self.seed = spec, int(samples), int(seed)
        self.evaluator = evaluator
        self.n_points = int(store.attrs.counts.points)
        lookup = mesh_lookup or store.mesh
        if objects is None:
            objs = np.flatnonzero(store.done & (store.objects.split == split))
        else:  # the run's validation objects (acbins.data.training_sets), in place of a split
            objs = np.asarray(objects, dtype=np.int64)
            objs = np.sort(objs[store.done[objs]])
        objs = objs[rng_for(Stream.MONITOR_VIEWS, seed, "sampling").permutation(len(objs))]
        self.views: list[tuple[int, int, np.ndarray, np.ndarray, np.ndarray, GraspOracle]] = []
        oracles: dict[int, GraspOracle] = {}
        per_object = max(1, math.ceil(views / max(len(objs), 1)))
        for i in objs.tolist():
            if len(self.views) >= views:
                break
            mesh = lookup(int(i))
            if mesh is None:
                continue
            v_all = store.views(int(i))
            ok_v = np.flatnonzero(np.asarray(v_all.n_points) >= MIN_POINTS)
            if len(ok_v) == 0:
                continue
            pick = rng_for(Stream.MONITOR_VIEWS, seed, "sampling", int(i)).permutation(ok_v)
            success = np.asarray(store.grasps(int(i)).success, dtype=bool)
            oracles[i] = GraspOracle(mesh)
            for v in pick[:per_object].tolist():
                if len(self.views) >= views:
                    break
                cam = np.asarray(v_all.camera_pose[v], dtype=np.float64)
                pts = np.asarray(v_all.points[v][: int(v_all.n_points[v])], dtype=np.float64)
                gt = se3.pose_from_7(np.asarray(v_all.grasps7[v], dtype=np.float64))[success]
                self.views.append((int(i), int(v), cam, pts, gt, oracles[i]))

    def __len__(self) -> int:
        return len(self.views)

    @torch.no_grad()
    def __call__(self, model: torch.nn.Module) -> dict[str, float | str]:
        if not isinstance(model, GraspCVAE):
            raise ValueError("the sample monitor needs a GoNet or GraspNet model")
        model.eval()
        spec = model.spec or self.spec or DEFAULT_BINS
        cfg = ModelConfig("gonet" if model.spec is not None else "graspnet")
        run = LoadedRun(model, cfg, spec, self.n_points, Path("(training)"))
        rows = []
        for i, v, cam, pts, gt, oracle in self.views:
            seed = seed_for(Stream.MONITOR_SAMPLES, self.seed, i, v)
            if model.spec is not None:
                asked = choose_bins(spec, pts, "pca", self.samples)
                res = sample_grasps(run, pts, asked, seed=seed)
                kept = res["in_bin"]
                targets = gt[M.coverage_targets(gt, np.unique(asked), spec)]
            else:
                res = sample_grasps(run, pts, np.zeros(self.samples, dtype=np.int64), seed=seed)
                kept = np.ones(self.samples, dtype=bool)
                targets = gt
            poses = res["poses"][kept]
            ok = oracle.label(cam @ poses) if len(poses) else np.zeros(0, dtype=bool)
            if self.evaluator is not None and len(poses):
                scores = score_grasps(self.evaluator, pts, poses, seed)
            else:
                scores = np.zeros(len(poses))
            best = M.best_cover_score(targets, poses, scores)
            cov = float(np.isfinite(best).mean()) if len(targets) else math.nan
            succ = float(ok.mean()) if len(ok) else 0.0
            if self.evaluator is not None and len(poses) and len(targets):
                c = M.success_coverage_curve(scores, ok, best)
                auc = M.curve_auc(c["coverage"], c["precision"])
            else:
                auc = succ * cov if math.isfinite(cov) else math.nan
            rows.append((float(kept.mean()), succ, cov, auc))
        a = np.asarray(rows, dtype=np.float64).reshape(-1, 4)

        def mean(col: int) -> float:
            x = a[:, col][np.isfinite(a[:, col])]
            return float(x.mean()) if x.size else math.nan

        return {
            "in_bin": mean(0),
            "success": mean(1),
            "coverage": mean(2),
            "auc": mean(3),
            "auc_scores": "evaluator" if self.evaluator is not None else "uniform",
            "views": float(len(rows)),
        }


__all__ = ["HeldOutSampling"]
