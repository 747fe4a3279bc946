"""GoNet / GraspNet / evaluator: shapes, gradients, the symmetric loss, overfitting one view."""

from __future__ import annotations

import numpy as np
import torch
from model_helpers import random_poses

from acbins import se3
from acbins.bins import BinSpec
from acbins.gripper import control_points as np_control_points
from acbins.gripper import symmetric_poses
from acbins.model.cvae import GraspCVAE, ModelConfig, bin_one_hot, build_model
from acbins.model.evaluator import GraspEvaluator
from acbins.model.losses import control_points, cvae_loss, evaluator_loss, symmetric_l1
from acbins.model.pointnet2 import PointNet2Config

torch.set_num_threads(1)
TINY = PointNet2Config(
    sa1=(16, 0.05, 8, (8, 8, 16)), sa2=(8, 0.1, 8, (16, 16, 32)), global_mlp=(32, 64), fc=(64, 64)
)
SPEC = BinSpec(8, 4)


def test_control_points_match_numpy_gripper():
    T = random_poses(np.random.default_rng(0), 10)
    ours = control_points(torch.from_numpy(se3.pose_to_7(T)))
    np.testing.assert_allclose(ours.numpy(), np_control_points(T), atol=1e-12)


def test_symmetric_loss_is_invariant_to_the_flip():
    rng = np.random.default_rng(1)
    true, pred = random_poses(rng, 32), random_poses(rng, 32)
    p = control_points(torch.from_numpy(se3.pose_to_7(pred)))
    a = symmetric_l1(p, control_points(torch.from_numpy(se3.pose_to_7(true))))
    b = symmetric_l1(p, control_points(torch.from_numpy(se3.pose_to_7(symmetric_poses(true)))))
    torch.testing.assert_close(a, b)
    # the flipped grasp is the same grasp: zero loss against itself, but not without the min
    t7 = torch.from_numpy(se3.pose_to_7(true))
    f7 = torch.from_numpy(se3.pose_to_7(symmetric_poses(true)))
    assert symmetric_l1(control_points(f7), control_points(t7)).max() < 1e-9
    assert (control_points(f7) - control_points(t7)).abs().sum(-1).mean(-1).min() > 0.01


def test_bin_one_hot_is_pitch_then_yaw():
    c = bin_one_hot(torch.tensor([[2, 5]]), SPEC)
    assert c.shape == (1, 12)
    assert c[0].nonzero().flatten().tolist() == [2, 4 + 5]


def test_gonet_graspnet_evaluator_shapes_and_gradients():
    torch.manual_seed(0)
    xyz = torch.randn(2, 64, 3) * 0.03
    g7 = torch.from_numpy(se3.pose_to_7(random_poses(np.random.default_rng(2), 10))).float()
    g7 = g7.reshape(2, 5, 7)
    labels = torch.randint(0, 4, (2, 5, 2))
    cases = ((GraspCVAE(SPEC, backbone=TINY), labels), (GraspCVAE(None, backbone=TINY), None))
    for model, lab in cases:
        pred, mu, logvar = model(xyz, g7, lab)
        assert pred.shape == (2, 5, 7) and mu.shape == (2, 5, 4) == logvar.shape
        torch.testing.assert_close(pred[..., 3:].norm(dim=-1), torch.ones(2, 5))
        assert (pred[..., 3] >= 0).all()
        loss, parts = cvae_loss(pred, g7, mu, logvar)
        loss.backward()
        assert set(parts) == {"recon", "kl"}
        assert all(p.grad is not None for p in model.parameters())
        asked = None if lab is None else labels[:, :1].expand(2, 7, 2)
        assert model.sample(xyz, 7, asked).shape == (2, 7, 7)
    ev = GraspEvaluator(TINY)
    logits = ev(xyz, g7)
    assert logits.shape == (2, 5)
    evaluator_loss(logits, torch.ones(2, 5)).backward()
    assert all(p.grad is not None for p in ev.parameters())


def test_model_config_round_trip():
    cfg = ModelConfig("gonet", 8, 4, backbone=TINY)
    again = ModelConfig.from_dict(cfg.as_dict())
    assert again == cfg
    assert isinstance(build_model(again), GraspCVAE)


def test_tiny_gonet_overfits_one_view():
    torch.manual_seed(0)
    rng = np.random.default_rng(3)
    xyz = torch.from_numpy(rng.normal(scale=0.03, size=(1, 128, 3))).float()
    true = random_poses(rng, 8)
    g7 = torch.from_numpy(se3.pose_to_7(true)).float()[None]
    labels = torch.from_numpy(SPEC.label_poses(true).astype(np.int64))[None]
    model = GraspCVAE(SPEC, backbone=TINY)
    opt = torch.optim.Adam(model.parameters(), 3e-3)
    first = None
    for _ in range(300):
        pred, mu, logvar = model(xyz, g7, labels)
        loss, parts = cvae_loss(pred, g7, mu, logvar)
        opt.zero_grad()
        loss.backward()
        opt.step()
        first = float(parts["recon"]) if first is None else first
    assert float(parts["recon"]) < first / 5


def _rigid_case(seed: int):
    g = torch.Generator().manual_seed(seed)
    xyz = torch.randn(2, 64, 3, generator=g) * 0.05
    rng = np.random.default_rng(seed)
    R = se3.random_rotations(rng, 2 * 3)
    q = torch.as_tensor(se3.quat_from_matrix(R), dtype=torch.float32).reshape(2, 3, 4)
    t = torch.randn(2, 3, 3, generator=g) * 0.05
    Q = torch.as_tensor(se3.random_rotations(rng, 1)[0], dtype=torch.float32)
    s = torch.tensor([0.3, -0.2, 0.5])
    qQ = torch.as_tensor(se3.quat_from_matrix(Q.double().numpy()), dtype=torch.float32)
    moved_q = torch.as_tensor(
        se3.quat_multiply(qQ.double().numpy(), q.double().numpy()), dtype=torch.float32
    )
    moved = (xyz @ Q.T + s, torch.cat([t @ Q.T + s, moved_q], -1))
    return (xyz, torch.cat([t, q], -1)), moved


def test_grasp_frame_evaluator_sees_only_the_cloud_relative_to_each_grasp():
    torch.manual_seed(0)
    (xyz, g7), (xyz2, g72) = _rigid_case(3)
    ev = GraspEvaluator(TINY, grasp_frame=True).eval()
    with torch.no_grad():
        a, b = ev(xyz, g7), ev(xyz2, g72)
    # moving the cloud and its grasps together changes nothing in the grasps' frames
    torch.testing.assert_close(a, b, atol=1e-4, rtol=1e-4)
    cam = GraspEvaluator(TINY, grasp_frame=False).eval()
    with torch.no_grad():
        assert not torch.allclose(cam(xyz, g7), cam(xyz2, g72), atol=1e-4)
    cfg = ModelConfig("evaluator", backbone=TINY, grasp_frame=True)
    assert ModelConfig.from_dict(cfg.as_dict()) == cfg
    assert build_model(cfg).grasp_frame
