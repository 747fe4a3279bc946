"""PointNet++ in plain torch: FPS, ball query, the split first layer, shapes and gradients."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from acbins.model.pointnet2 import PointNet2, PointNet2Config, ball_query, farthest_point_sample

torch.set_num_threads(1)
TINY = PointNet2Config(
    sa1=(16, 0.3, 8, (8, 8, 16)), sa2=(8, 0.6, 8, (16, 16, 16)), global_mlp=(16, 32), fc=(32, 32)
)


def _numpy_fps(x: np.ndarray, n: int) -> list[int]:
    chosen, d = [0], np.full(len(x), np.inf)
    for _ in range(n - 1):
        d = np.minimum(d, ((x - x[chosen[-1]]) ** 2).sum(-1))
        chosen.append(int(d.argmax()))
    return chosen


def test_fps_matches_greedy_reference_and_is_deterministic():
    x = torch.rand(2, 200, 3, generator=torch.Generator().manual_seed(0))
    idx = farthest_point_sample(x, 32)
    assert idx.shape == (2, 32)
    for b in range(2):
        assert idx[b].tolist() == _numpy_fps(x[b].numpy().astype(np.float64), 32)
        assert len(set(idx[b].tolist())) == 32
    assert torch.equal(idx, farthest_point_sample(x, 32))


def test_ball_query_returns_neighbours_within_radius_lowest_first():
    x = torch.rand(1, 300, 3, generator=torch.Generator().manual_seed(1))
    centres = x[:, :10]
    r, k = 0.2, 16
    idx = ball_query(x, centres, r, k)
    assert idx.shape == (1, 10, k)
    d = torch.cdist(centres, x)[0]
    for s in range(10):
        inside = torch.nonzero(d[s] <= r).flatten().tolist()
        want = inside[:k] + [inside[0]] * max(0, k - len(inside))
        assert idx[0, s].tolist() == want


def test_copy_features_equal_broadcast_point_features():
    torch.manual_seed(0)
    a = PointNet2(0, TINY, copy_features=5).eval()
    b = PointNet2(5, TINY).eval()
    b.load_state_dict(a.state_dict())
    xyz = torch.rand(2, 64, 3)
    copies = torch.randn(2, 3, 5)
    out_a = a(xyz, copies=copies)
    out_b = b(xyz, copies[:, :, None].expand(2, 3, 64, 5))
    assert out_a.shape == (2, 3, 32)
    torch.testing.assert_close(out_a, out_b, rtol=1e-5, atol=1e-5)


def test_shapes_gradients_and_width():
    net = PointNet2(1, TINY)
    xyz = torch.rand(3, 50, 3, requires_grad=True)
    feats = torch.rand(3, 50, 1)
    out = net(xyz, feats)
    assert out.shape == (3, 1, 32)
    out.sum().backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in net.parameters())
    assert xyz.grad is not None and xyz.grad.abs().sum() > 0
    full = PointNet2(0, PointNet2Config(), copy_features=4)
    small = PointNet2(0, PointNet2Config(width=0.25), copy_features=4)
    assert full.out_dim == 1024 and small.out_dim == 256
    assert sum(p.numel() for p in small.parameters()) < sum(p.numel() for p in full.parameters())


def test_wrong_inputs_are_refused():
    net = PointNet2(1, TINY)
    with pytest.raises(ValueError, match="point features"):
        net(torch.rand(1, 20, 3))
    with pytest.raises(ValueError, match="features must be"):
        net(torch.rand(1, 20, 3), torch.rand(1, 20, 2))
