"""`acbins.evaluate.baselines`, `.refine` and `.judges`, alone and in `run_evaluation`."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from model_helpers import random_poses
from store_factory import make_store
from test_evaluate_run import _cfg, setup, sphere  # noqa: F401 -- the module fixture

from acbins import se3
from acbins.bins import BinSpec
from acbins.conventions import FINGERTIP_OFFSET
from acbins.evaluate import baselines as B
from acbins.evaluate import judges as J
from acbins.evaluate import methods as Mth
from acbins.evaluate import refine as Rf
from acbins.evaluate import run as R
from acbins.model.losses import control_points, symmetric_l1
from acbins.model.metrics import chordal_mean, collect_grasps

torch.set_num_threads(1)


def test_approach_frames_are_rotations_with_the_approach_as_z():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(50, 3))
    a[0] = [1.0, 0.0, 0.0]  # the helper-axis switch
    R = B.approach_frames(a, rng.uniform(0, 2 * np.pi, 50))
    np.testing.assert_allclose(R[:, :, 2], a / np.linalg.norm(a, axis=1, keepdims=True),
                               atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.tile(np.eye(3), (50, 1, 1)),
                               atol=1e-12)  # fmt: skip
    assert np.allclose(np.linalg.det(R), 1.0)
    # a roll of pi/2 turns the closing axis onto the previous y axis
    R0 = B.approach_frames(a[:1], np.array([0.0]))
    R1 = B.approach_frames(a[:1], np.array([np.pi / 2]))
    np.testing.assert_allclose(R1[0, :, 0], R0[0, :, 1], atol=1e-12)


def test_geometric_grasps_approach_the_bin_centre_at_the_centroid():
    spec = BinSpec(8, 4)
    rng = np.random.default_rng(1)
    points = rng.normal(0.0, 0.03, size=(300, 3)) + np.array([0.05, -0.02, 0.8])
    asked = rng.integers(spec.n_bins, size=200)
    T = B.geometric_grasps(spec, points, asked, np.random.default_rng(2))
    a = T[:, :3, 2]
    np.testing.assert_allclose(a, spec.centre_direction(asked), atol=1e-12)
    assert (spec.flat(spec.label_poses(T)) == asked).all()  # every sample in its bin
    tip = T[:, :3, 3] + FINGERTIP_OFFSET * a
    off = tip - points.mean(axis=0)
    depth = np.einsum("ij,ij->i", off, a)
    np.testing.assert_allclose(off, depth[:, None] * a, atol=1e-12)  # on the centroid's line
    lo, hi = B.GEOMETRIC_DEPTH
    assert depth.min() >= lo and depth.max() <= hi and depth.std() > 0.01
    rolls = np.arctan2(T[:, 1, 0], T[:, 0, 0])
    assert np.unique(np.round(rolls, 3)).size > 100  # random roll


def test_bin_means_fit_each_bin_better_than_the_overall_mean(tmp_path):
    fs = make_store(tmp_path / "s.zarr", n_objects=6, n_grasps=40, specs=("y4p2",))
    spec = BinSpec(4, 2)
    means = B.fit_bin_means(fs.path, spec, steps=200)
    from acbins.data import ViewDataset

    data = collect_grasps(ViewDataset(fs.path, spec=spec, split="train", k=B.FIT_GRASPS_PER_VIEW))
    counts = data.flat.bincount(minlength=spec.n_bins).numpy()
    assert np.array_equal(means.fitted, counts > 0)
    table = torch.from_numpy(means.table).float()
    overall = chordal_mean(data.g7)
    for b in np.flatnonzero(counts >= 5):
        g = data.g7[data.flat == b]
        mine = symmetric_l1(control_points(table[b].expand_as(g)), control_points(g)).mean()
        other = symmetric_l1(control_points(overall.expand_as(g)), control_points(g)).mean()
        assert float(mine) < float(other)
    pts = np.random.default_rng(0).normal(size=(20, 3))
    T = B.bin_mean_grasps(means, pts, np.array([0, 0, 3]))
    np.testing.assert_allclose(T[0, :3, 3], means.table[0, :3] + pts.mean(0), atol=1e-12)
    assert np.allclose(T[0], T[1]) and se3.is_rigid(T).all()


# --- refinement -------------------------------------------------------------------------------
TARGET = torch.tensor([0.03, -0.02, 0.05])


def toy_logits(g7: torch.Tensor) -> torch.Tensor:
    """Success rises towards TARGET and towards an approach along +z (a toy evaluator)."""
    from acbins.model.losses import quat_to_matrix

    d2 = ((g7[:, :3] - TARGET) ** 2).sum(-1)
    return 2.0 - 400.0 * d2 + 2.0 * quat_to_matrix(g7[:, 3:7])[:, 2, 2]


def _start(n: int = 16) -> torch.Tensor:
    T = random_poses(np.random.default_rng(3), n)
    return torch.from_numpy(se3.pose_to_7(T).astype(np.float32))


def test_gradient_refinement_moves_uphill_in_capped_steps():
    x = _start()
    prev, before = x, toy_logits(x)
    for _ in range(5):
        nxt = Rf.refine_gradient(toy_logits, prev, 1)
        step = (nxt[:, :3] - prev[:, :3]).norm(dim=-1)
        assert float(step.max()) <= Rf.MAX_TRANSLATION_STEP + 1e-6
        prev = nxt
    after = toy_logits(prev)
    assert (after > before).all()
    assert float((prev[:, :3] - TARGET).norm(dim=-1).mean()) < float(
        (x[:, :3] - TARGET).norm(dim=-1).mean()
    )
    np.testing.assert_allclose(prev[:, 3:].norm(dim=-1).numpy(), 1.0, atol=1e-5)


def test_metropolis_refinement_raises_the_mean_probability_and_is_seeded():
    x = _start(64)
    gen = lambda: torch.Generator().manual_seed(0)  # noqa: E731
    a = Rf.refine_metropolis(toy_logits, x, 30, gen())
    assert torch.equal(a, Rf.refine_metropolis(toy_logits, x, 30, gen()))
    assert float(torch.sigmoid(toy_logits(a)).mean()) > float(torch.sigmoid(toy_logits(x)).mean())


def test_rotation_vectors_become_the_rotations_they_name():
    w = torch.tensor([[0.0, 0.0, math.pi / 2], [0.0, 0.0, 0.0], [1e-5, 0.0, 0.0]])
    q = Rf.quat_from_rotvec(w)
    want = se3.quat_from_matrix(se3.rotation_about(np.array([[0, 0, 1.0]] * 3), w.norm(dim=-1)))
    np.testing.assert_allclose(q.numpy()[:2], want[:2], atol=1e-7)
    np.testing.assert_allclose(q.norm(dim=-1).numpy(), 1.0, atol=1e-7)


# --- judges -----------------------------------------------------------------------------------
def test_judges_oracle_physics_and_both():
    mesh = sphere(0)
    poses = random_poses(np.random.default_rng(0), 5)
    fake = lambda m, p, info: np.arange(len(p)) % 2 == 0  # noqa: E731
    o = J.make_judges("oracle", mesh)
    assert o.topk is None and o.primary(poses).dtype == bool
    p = J.make_judges("physics", mesh, physics=fake)
    assert p.topk is None and p.primary(poses).tolist() == [True, False, True, False, True]
    b = J.make_judges("both", mesh, physics=fake)
    assert np.array_equal(b.primary(poses), o.primary(poses)) and b.topk(poses).sum() == 3
    with pytest.raises(J.JudgeUnavailable, match="must be one of"):
        J.check_judge("robot")


def test_physics_unavailable_is_refused_clearly(monkeypatch):
    from acbins.grasps import judges as seam

    monkeypatch.setattr(seam, "PHYSICS_JUDGE", ("acbins_no_such_module", "judge_grasps"))
    with pytest.raises(J.JudgeUnavailable, match="physics judge"):
        J.check_judge("both")


# --- in the runner ----------------------------------------------------------------------------
def test_run_with_baselines_refinement_and_both_judges(setup, monkeypatch):  # noqa: F811
    monkeypatch.setattr(J, "physics_function", lambda: (lambda m, p, info: np.ones(len(p), bool)))
    cfg = _cfg(setup, views=1, samples=24, topk_samples=12, topk=4, baselines=True,
               refine_steps=1, judge="both")  # fmt: skip
    res = R.run_evaluation(cfg, mesh_lookup=sphere)
    assert res.methods == Mth.method_names(["y8p4", "y4p2"], baselines=True, refined=True)
    assert {t["method"] for t in res.trials} == set(res.methods)
    s = res.summary
    for lab in ("y8p4", "y4p2"):
        for strat in Mth.STRATEGIES:
            assert s[f"geometric[{lab}]/{strat}"]["ratio_kept"] == 1.0  # built in its bin
            assert f"bin-mean[{lab}]/{strat}+refine" in s
    for t in res.trials:  # the fake physics judge passes every grasp it is shown
        assert t["topk_success_physics"] == (0.0 if t["kept"] == 0 else 1.0)
    # refinement keeps only samples still in their bins: never more than before
    for m in res.methods:
        if m.endswith("+refine") and m != "graspnet+refine":
            assert s[m]["ratio_kept"] <= s[m[: -len("+refine")]]["ratio_kept"] + 1e-12


def test_run_refuses_an_unknown_refinement(setup):  # noqa: F811
    with pytest.raises(ValueError, match="refine"):
        R.run_evaluation(_cfg(setup, refine_steps=1, refine="newton"), mesh_lookup=sphere)
