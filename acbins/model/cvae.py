"""GoNet and its unconstrained baseline GraspNet: CVAEs over grasps, and the grasp evaluator.

Frames and units: point clouds and grasps are in the camera frame (OpenCV axes), metres, with
the cloud centred on its mean and the grasps shifted alike (6-DOF GraspNet's input convention).
Grasps are 7 numbers: translation, then a unit quaternion w, x, y, z (``acbins.conventions``).

* GoNet (Weng, Lu, Lundell, Kragic): encoder q(z | O, C, G), decoder p(G | O, C, z), latent 4.
  The bin condition C enters as point-wise features: **a one-hot pitch bin (``np`` entries)
  followed by a one-hot yaw bin (``ny`` entries)**, repeated on every point. The grasp G (7
  numbers) is a point-wise feature of the encoder, the latent z of the decoder.
* *Deviation, off by default* (``copies_head=True``, the ``cpu-small`` training preset): the
  per-copy features (encoder: G and C; decoder: z and C; GraspNet: without C) are also
  concatenated to the global feature before the fully connected layers, a short path from the
  condition and the latent to the output; the point-wise input stays as in the paper. Measured
  on this CPU, a small model without it ignores z (posterior collapse even at KL weight 0) and
  is slow to follow C (docs/learning.md).
* GraspNet (Mousavian et al. 2019): the same CVAE without C (``spec=None``). Its paper used
  latent 2; here the latent defaults to GoNet's 4 so that the two differ only by C.
* The evaluator lives in :mod:`acbins.model.evaluator`; :func:`build_model` builds any of the
  three from a :class:`ModelConfig`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import torch
from torch import nn

from acbins.bins import BinSpec
from acbins.model.evaluator import GraspEvaluator
from acbins.model.pointnet2 import PointNet2, PointNet2Config

LATENT = 4  # GoNet's latent size


def unit_quaternion(q: torch.Tensor) -> torch.Tensor:
    """Normalise ``(..., 4)`` quaternions (w, x, y, z) and flip them to ``w >= 0``."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return torch.where(q[..., :1] < 0, -q, q)


def bin_one_hot(labels: torch.Tensor, spec: BinSpec) -> torch.Tensor:
    """GoNet's condition C of labels ``[c_pitch, c_yaw] (..., 2)``: one-hot pitch (``np``)
    followed by one-hot yaw (``ny``), float ``(..., np + ny)``."""
    lab = labels.long()
    pitch = nn.functional.one_hot(lab[..., 0], spec.np)
    yaw = nn.functional.one_hot(lab[..., 1], spec.ny)
    return torch.cat([pitch, yaw], dim=-1).float()


@dataclass(frozen=True)
class ModelConfig:
    """Everything needed to rebuild a model (stored in checkpoints)."""

    kind: str  # "gonet", "graspnet" or "evaluator"
    ny: int | None = None  # bins of GoNet's condition; None for graspnet / evaluator
    np: int | None = None
    latent: int = LATENT
    backbone: PointNet2Config = field(default_factory=PointNet2Config)
    copies_head: bool = False  # G / z and C also enter the FC head (a deviation, see above)
    grasp_frame: bool = False  # evaluator: its input in each grasp's frame (evaluator.py)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ModelConfig:
        b = dict(d.get("backbone", {}))
        for k in ("sa1", "sa2"):
            if k in b:
                npoint, r, ns, mlp = b[k]
                b[k] = (int(npoint), float(r), int(ns), tuple(mlp))
        for k in ("global_mlp", "fc"):
            if k in b:
                b[k] = tuple(b[k])
        return cls(
            kind=d["kind"],
            ny=d.get("ny"),
            np=d.get("np"),
            latent=int(d.get("latent", LATENT)),
            backbone=PointNet2Config(**b),
            copies_head=bool(d.get("copies_head", False)),
            grasp_frame=bool(d.get("grasp_frame", False)),
        )

    @property
    def spec(self) -> BinSpec | None:
        return None if self.ny is None or self.np is None else BinSpec(self.ny, self.np)


class GraspCVAE(nn.Module):
    """GoNet (``spec`` given) or GraspNet (``spec=None``); see the module docstring.

    Shapes: ``xyz (B, N, 3)`` centred cloud; ``grasps7 (B, K, 7)``; ``labels (B, K, 2)``
    ``[c_pitch, c_yaw]``; latents ``(B, K, latent)``. ``copies_head``: the per-copy features
    also enter the FC heads (see the module docstring).
    """

    def __init__(
        self,
        spec: BinSpec | None,
        latent: int = LATENT,
        backbone: PointNet2Config | None = None,
        copies_head: bool = False,
    ) -> None:
        super().__init__()
        self.spec = spec
        self.latent = int(latent)
        cond = 0 if spec is None else spec.np + spec.ny
        self.cond_dim = cond
        self.copies_head = bool(copies_head)
        enc, dec = 7 + cond, self.latent + cond
        backbone = backbone or PointNet2Config()
        self.encoder = PointNet2(
            0, backbone, copy_features=enc, head_features=enc if self.copies_head else 0
        )
        self.mu = nn.Linear(self.encoder.out_dim, self.latent)
        self.logvar = nn.Linear(self.encoder.out_dim, self.latent)
        self.decoder = PointNet2(
            0, backbone, copy_features=dec, head_features=dec if self.copies_head else 0
        )
        self.quat = nn.Linear(self.decoder.out_dim, 4)
        self.trans = nn.Linear(self.decoder.out_dim, 3)

    def _condition(self, labels: torch.Tensor | None, like: torch.Tensor) -> list[torch.Tensor]:
        if self.spec is None:
            return []
        if labels is None:
            raise ValueError("GoNet needs the bin labels [c_pitch, c_yaw] of every grasp")
        return [bin_one_hot(labels, self.spec).to(like.dtype)]

    def encode(
        self, xyz: torch.Tensor, grasps7: torch.Tensor, labels: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """q(z | O, C, G): ``mu``, ``logvar`` ``(B, K, latent)``."""
        per_copy = torch.cat([grasps7, *self._condition(labels, grasps7)], dim=-1)
        h = self.encoder(xyz, copies=per_copy, head=per_copy if self.copies_head else None)
        return self.mu(h), self.logvar(h)

    def decode(
        self, xyz: torch.Tensor, z: torch.Tensor, labels: torch.Tensor | None = None
    ) -> torch.Tensor:
        """p(G | O, C, z): grasps ``(B, K, 7)``, translation then unit quaternion (w >= 0)."""
        per_copy = torch.cat([z, *self._condition(labels, z)], dim=-1)
        h = self.decoder(xyz, copies=per_copy, head=per_copy if self.copies_head else None)
        return torch.cat([self.trans(h), unit_quaternion(self.quat(h))], dim=-1)

    def forward(
        self,
        xyz: torch.Tensor,
        grasps7: torch.Tensor,
        labels: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Reconstruct ``grasps7`` through a reparameterised latent: ``(pred7, mu, logvar)``."""
        mu, logvar = self.encode(xyz, grasps7, labels)
        eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
        z = mu + eps * (0.5 * logvar).exp()
        return self.decode(xyz, z, labels), mu, logvar

    @torch.no_grad()
    def sample(
        self,
        xyz: torch.Tensor,
        n: int,
        labels: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Decode ``n`` latents drawn from N(0, I) per cloud: grasps ``(B, n, 7)``; GoNet needs
        ``labels (B, n, 2)`` (the bin asked of each sample)."""
        z = torch.randn(
            (xyz.shape[0], n, self.latent), generator=generator, device=xyz.device,
            dtype=xyz.dtype,
        )  # fmt: skip
        return self.decode(xyz, z, labels)


def build_model(config: ModelConfig) -> nn.Module:
    """The model of ``config``: GraspCVAE (gonet / graspnet) or GraspEvaluator."""
    if config.kind == "gonet":
        if config.spec is None:
            raise ValueError("gonet needs a bin resolution (ny, np)")
        return GraspCVAE(config.spec, config.latent, config.backbone, config.copies_head)
    if config.kind == "graspnet":
        return GraspCVAE(None, config.latent, config.backbone, config.copies_head)
    if config.kind == "evaluator":
        return GraspEvaluator(config.backbone, config.grasp_frame)
    raise ValueError(f"unknown model kind {config.kind!r}: gonet, graspnet or evaluator")
