"""PointNet++ (Qi et al., 2017) in plain PyTorch: farthest-point sampling, ball query, grouping.

No CUDA extension: every op is a tensor op, so the same code runs on CPU and CUDA. Coordinates
are in whatever frame the caller gives (acbins: the camera frame, centred on the cloud's mean),
metres. The default sizes are 6-DOF GraspNet's (Mousavian et al., ICCV 2019, the PyTorch port of
NVlabs/6dof-graspnet): SA(128 centres, r 0.02, 64 neighbours, MLP 64-64-128), SA(32, r 0.04,
128, 128-128-256), global SA(256-256-512), then fully connected 1024-1024. ``width`` scales
every channel count, for small CPU models.

Shapes: a batch holds ``B`` point clouds of ``N`` points (``xyz (B, N, 3)``) and, per cloud,
``M`` feature *copies* (``features (B, M, N, C)``): a CVAE feeds one cloud with many grasps (or
latents) as point-wise features. Sampling and neighbourhoods depend only on ``xyz``, so they are
computed once per cloud and shared by its ``M`` copies; the output is ``(B, M, out_dim)``.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn


def farthest_point_sample(xyz: torch.Tensor, n: int, start: int = 0) -> torch.Tensor:
    """Indices ``(B, n)`` (int64) of ``n`` farthest points of ``xyz (B, N, 3)``.

    Deterministic: starts at point ``start`` of every cloud (so training is reproducible), then
    repeatedly takes the point farthest from those already chosen. With ``n >= N`` the first
    ``N`` picks are a permutation and further picks repeat points (distance 0)."""
    B, N, _ = xyz.shape
    idx = torch.empty(B, n, dtype=torch.long, device=xyz.device)
    dist = torch.full((B, N), float("inf"), dtype=xyz.dtype, device=xyz.device)
    far = torch.full((B,), int(start), dtype=torch.long, device=xyz.device)
    rows = torch.arange(B, device=xyz.device)
    for i in range(n):
        idx[:, i] = far
        centre = xyz[rows, far]  # (B, 3)
        dist = torch.minimum(dist, ((xyz - centre[:, None]) ** 2).sum(-1))
        far = dist.argmax(-1)
    return idx


def ball_query(xyz: torch.Tensor, centres: torch.Tensor, radius: float, k: int) -> torch.Tensor:
    """Indices ``(B, S, k)`` of up to ``k`` points of ``xyz (B, N, 3)`` within ``radius`` of
    each of ``centres (B, S, 3)``, lowest index first (as the reference CUDA kernel does).

    Slots beyond the neighbours found repeat the first one; a centre with no neighbour (not
    possible when the centres are points of ``xyz``) gets its nearest point."""
    N = xyz.shape[1]
    d2 = torch.cdist(centres, xyz) ** 2  # (B, S, N)
    ar = torch.arange(N, device=xyz.device).expand_as(d2)
    cand = torch.where(d2 <= radius * radius, ar, torch.full_like(ar, N))
    kk = min(k, N)
    first = cand.topk(kk, dim=-1, largest=False).values.sort(-1).values  # (B, S, kk)
    nearest = d2.argmin(-1, keepdim=True)
    head = torch.where(first[..., :1] == N, nearest, first[..., :1])
    out = torch.where(first == N, head.expand_as(first), first)
    if kk < k:
        out = torch.cat([out, head.expand(*head.shape[:-1], k - kk)], dim=-1)
    return out


def gather_points(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``x (B, N, C)`` indexed by ``idx (B, ...)`` along N: ``(B, ..., C)``."""
    B = x.shape[0]
    flat = idx.reshape(B, -1)
    out = torch.gather(x, 1, flat[..., None].expand(-1, -1, x.shape[-1]))
    return out.reshape(*idx.shape, x.shape[-1])


def gather_copies(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``x (B, M, N, C)`` indexed by ``idx (B, ...)`` along N, shared by the M copies:
    ``(B, M, ..., C)``."""
    B, M, _, C = x.shape
    flat = idx.reshape(B, 1, -1, 1).expand(-1, M, -1, C)
    return torch.gather(x, 2, flat).reshape(B, M, *idx.shape[1:], C)


class _LastDimBatchNorm(nn.BatchNorm1d):
    """BatchNorm over the last axis, statistics over all the others."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shape = x.shape
        return super().forward(x.reshape(-1, shape[-1])).reshape(shape)


def _layers(channels: Sequence[int], norm: bool) -> list[nn.Module]:
    layers: list[nn.Module] = []
    for c_in, c_out in itertools.pairwise(channels):
        layers.append(nn.Linear(c_in, c_out, bias=not norm))
        layers.append(_LastDimBatchNorm(c_out) if norm else nn.Identity())
        layers.append(nn.ReLU())
    return layers


class SharedMLP(nn.Module):
    """Point-wise Linear -> BatchNorm -> ReLU layers over the last axis of any shape."""

    def __init__(self, channels: Sequence[int], norm: bool = True) -> None:
        super().__init__()
        self.net = nn.Sequential(*_layers(channels, norm))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class SetAbstraction(nn.Module):
    """One PointNet++ set-abstraction level: ``npoint`` FPS centres, ball query of ``nsample``
    neighbours within ``radius`` (metres), [relative xyz, point features, copy features]
    through a shared MLP, max pool. ``npoint=None`` is the global level (all points, absolute
    xyz, as in PointNet++'s group-all).

    The first layer is linear in its input, so it is split by input part: the point features'
    share is computed once per source point and then gathered, and the copy features' share
    (constant over the points) is added by broadcasting. The result equals the concatenated
    input through one Linear, without materialising the grouped input.
    """

    def __init__(
        self,
        npoint: int | None,
        radius: float | None,
        nsample: int | None,
        in_features: int,
        mlp: Sequence[int],
        norm: bool = True,
        copy_features: int = 0,
    ) -> None:
        super().__init__()
        self.npoint, self.radius, self.nsample = npoint, radius, nsample
        self.in_features, self.copy_features = int(in_features), int(copy_features)
        self.first = nn.Linear(3 + self.in_features + self.copy_features, mlp[0], bias=not norm)
        first_rest = [_LastDimBatchNorm(mlp[0]) if norm else nn.Identity(), nn.ReLU()]
        self.rest = nn.Sequential(*first_rest, *_layers(mlp, norm))
        self.out_features = int(mlp[-1])

    def _first(
        self,
        rel: torch.Tensor,
        point_pre: torch.Tensor | None,
        copies: torch.Tensor | None,
    ) -> torch.Tensor:
        W = self.first.weight
        h = rel @ W[:, :3].T  # (B, 1, S, k, h)
        if point_pre is not None:
            h = h + point_pre
        if copies is not None:
            h = h + (copies @ W[:, 3 + self.in_features :].T)[:, :, None, None]
        if self.first.bias is not None:
            h = h + self.first.bias
        return h

    def forward(
        self,
        xyz: torch.Tensor,
        features: torch.Tensor | None,
        copies: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor | None, torch.Tensor]:
        """``xyz (B, N, 3)``, point features ``(B, M, N, C)``, copy features ``(B, M, Cc)``
        (constant over the points) -> centres ``(B, S, 3)`` (None for the global level) and
        their features ``(B, M, S, out)``."""
        B = xyz.shape[0]
        M = (
            features.shape[1] if features is not None
            else copies.shape[1] if copies is not None else 1
        )  # fmt: skip
        pre = None
        if features is not None:
            pre = features @ self.first.weight[:, 3 : 3 + self.in_features].T  # (B, M, N, h)
        if self.npoint is None:
            h = self._first(xyz[:, None, None], None if pre is None else pre[:, :, None], copies)
            h = h.expand(B, M, *h.shape[2:])
            return None, self.rest(h).amax(dim=-2)
        assert self.radius is not None and self.nsample is not None
        centres_idx = farthest_point_sample(xyz.detach(), self.npoint)
        centres = gather_points(xyz, centres_idx)  # (B, S, 3)
        nbr = ball_query(xyz.detach(), centres.detach(), self.radius, self.nsample)  # (B, S, k)
        rel = gather_points(xyz, nbr) - centres[:, :, None]  # (B, S, k, 3)
        h = self._first(rel[:, None], None if pre is None else gather_copies(pre, nbr), copies)
        h = h.expand(B, M, *h.shape[2:])
        return centres, self.rest(h).amax(dim=-2)


@dataclass(frozen=True)
class PointNet2Config:
    """Sizes of :class:`PointNet2`. Defaults: 6-DOF GraspNet's (see the module docstring)."""

    sa1: tuple[int, float, int, tuple[int, ...]] = (128, 0.02, 64, (64, 64, 128))
    sa2: tuple[int, float, int, tuple[int, ...]] = (32, 0.04, 128, (128, 128, 256))
    global_mlp: tuple[int, ...] = (256, 256, 512)
    fc: tuple[int, ...] = (1024, 1024)
    width: float = 1.0
    norm: bool = True

    def scaled(self, channels: Sequence[int]) -> tuple[int, ...]:
        return tuple(max(4, round(c * self.width)) for c in channels)


class PointNet2(nn.Module):
    """PointNet++ backbone: two SA levels, the global SA, then fully connected layers.

    ``forward(xyz (B, N, 3), features (B, [M,] N, C) | None, copies (B, M, Cc) | None)
    -> (B, M, out_dim)``: ``features`` vary over the points (``in_features`` = C), ``copies``
    are per-copy features repeated on every point (``copy_features`` = Cc), e.g. a CVAE's grasp,
    latent or bin condition; both enter the first level as point-wise features. ``head (B, M,
    Ch)`` (``head_features`` = Ch, default none) is concatenated to the global feature before
    the fully connected layers (a shortcut for a condition, see :class:`GraspCVAE`).
    """

    def __init__(
        self,
        in_features: int,
        config: PointNet2Config | None = None,
        copy_features: int = 0,
        head_features: int = 0,
    ) -> None:
        super().__init__()
        cfg = config or PointNet2Config()
        self.config = cfg
        self.in_features, self.copy_features = int(in_features), int(copy_features)
        self.head_features = int(head_features)
        np1, r1, k1, m1 = cfg.sa1
        np2, r2, k2, m2 = cfg.sa2
        self.sa1 = SetAbstraction(
            np1, r1, k1, self.in_features, cfg.scaled(m1), cfg.norm, self.copy_features
        )
        self.sa2 = SetAbstraction(np2, r2, k2, self.sa1.out_features, cfg.scaled(m2), cfg.norm)
        self.sa3 = SetAbstraction(
            None, None, None, self.sa2.out_features, cfg.scaled(cfg.global_mlp), cfg.norm
        )
        fc = cfg.scaled(cfg.fc)
        self.fc = SharedMLP([self.sa3.out_features + self.head_features, *fc], norm=cfg.norm)
        self.out_dim = fc[-1]

    def forward(
        self,
        xyz: torch.Tensor,
        features: torch.Tensor | None = None,
        copies: torch.Tensor | None = None,
        head: torch.Tensor | None = None,
    ) -> torch.Tensor:
        if xyz.dim() != 3 or xyz.shape[-1] != 3:
            raise ValueError(f"xyz must be (B, N, 3), got {tuple(xyz.shape)}")
        if (features is None) != (self.in_features == 0):
            raise ValueError(f"this PointNet2 takes {self.in_features} point features")
        if (copies is None) != (self.copy_features == 0):
            raise ValueError(f"this PointNet2 takes {self.copy_features} copy features")
        if features is not None:
            if features.dim() == 3:
                features = features[:, None]
            if features.shape[-1] != self.in_features or features.shape[2] != xyz.shape[1]:
                raise ValueError(
                    f"features must be (B, M, {xyz.shape[1]}, {self.in_features}), "
                    f"got {tuple(features.shape)}"
                )
        if (head is None) != (self.head_features == 0):
            raise ValueError(f"this PointNet2 takes {self.head_features} head features")
        if copies is not None and copies.shape[-1] != self.copy_features:
            raise ValueError(
                f"copies must be (B, M, {self.copy_features}), got {tuple(copies.shape)}"
            )
        c1, f1 = self.sa1(xyz, features, copies)
        assert c1 is not None
        c2, f2 = self.sa2(c1, f1)
        assert c2 is not None
        _, g = self.sa3(c2, f2)  # (B, M, 1, C)
        g = g[:, :, 0]
        if head is not None:
            g = torch.cat([g, head.to(g.dtype).expand(*g.shape[:2], -1)], dim=-1)
        return self.fc(g)
