"""The CVAE's KL term: its weight per training step and free bits per latent dimension.

Why: at the papers' constant weight 0.01 our CPU-trained GoNet's posterior collapsed (held-out
KL ~0 nats, docs/learning.md): the decoder learnt the per-bin mean grasp and samples in one
bin hardly spread. Two common remedies, both optional, neither in the GoNet / 6-DOF GraspNet
papers:

* a **schedule** of the weight ``eta(step)``: ``constant`` (the papers': ``weight`` always),
  ``warmup`` (linear from 0 to ``weight`` over ``warmup`` steps; Bowman et al. 2016), or
  ``cyclical`` (every ``cycle`` steps the weight ramps linearly from 0 to ``weight`` over the
  first ``ramp`` fraction of the cycle, then holds; Fu et al. 2019). ``warmup`` > 0 with the
  ``constant`` kind ramps too (what ``--kl-warmup`` always did), so older run configs resume the
  same way.
* **free bits** (Kingma et al. 2016) per latent dimension: the KL of dimension ``d``, averaged
  over the batch's grasps, enters the objective as ``max(free_bits, KL_d)``: below ``free_bits``
  nats a dimension is not pushed further towards the prior, so it can keep information.

Validation always uses the full ``weight`` and no free bits (the true KL), so epochs compare.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from acbins.model.choices import KLScheduleKind

KINDS: tuple[str, ...] = tuple(k.value for k in KLScheduleKind)


@dataclass(frozen=True)
class KLSchedule:
    """The KL weight per step; lengths in optimizer steps, ``free_bits`` in nats per dim."""

    kind: str = "constant"
    weight: float = 0.01
    warmup: int = 0
    cycle: int = 0
    ramp: float = 0.5
    free_bits: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"KL schedule must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.weight < 0 or self.warmup < 0 or self.free_bits < 0:
            raise ValueError("KL weight, warm-up and free bits must be >= 0")
        if self.kind == "warmup" and self.warmup <= 0:
            raise ValueError("--kl-schedule warmup needs --kl-warmup STEPS > 0")
        if self.kind == "cyclical" and (self.cycle <= 0 or not 0.0 < self.ramp <= 1.0):
            raise ValueError("--kl-schedule cyclical needs --kl-cycle STEPS > 0, 0 < ramp <= 1")

    def weight_at(self, step: int) -> float:
        """The training weight at optimizer step ``step`` (0-based: the step being taken)."""
        w = float(self.weight)
        if self.kind == "cyclical":
            phase = (step % self.cycle) / (self.ramp * self.cycle)
            w *= min(1.0, phase)
        if self.warmup > 0 and self.kind != "cyclical":
            w *= min(1.0, step / self.warmup)
        return w

    def describe(self) -> str:
        """One line for the run's start message."""
        text = f"KL {self.kind} {self.weight:g}"
        if self.warmup and self.kind != "cyclical":
            text += f" (warm-up {self.warmup} steps)"
        if self.kind == "cyclical":
            text += f" (cycle {self.cycle} steps, ramp {self.ramp:g})"
        if self.free_bits:
            text += f", free bits {self.free_bits:g} nats/dim"
        return text


def kl_per_dim(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(mu, exp(logvar)) || N(0, 1)) per latent dimension ``(..., D)``, nats."""
    return -0.5 * (1 + logvar - mu.pow(2) - logvar.exp())


def kl_objective(
    mu: torch.Tensor, logvar: torch.Tensor, mask: torch.Tensor | None, free_bits: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(objective, kl)``: the KL term to weight in the loss, and the true mean KL (nats,
    summed over dims) over the grasps where ``mask`` is true. With ``free_bits`` > 0 the
    objective is ``sum_d max(free_bits, mean_grasps KL_d)``; else it equals ``kl``."""
    per = kl_per_dim(mu, logvar)  # (..., D)
    flat = per.reshape(-1, per.shape[-1])
    if mask is not None:
        m = mask.reshape(-1).to(per.dtype)
        mean_d = (flat * m[:, None]).sum(0) / m.sum().clamp_min(1.0)
    else:
        mean_d = flat.mean(0)
    kl = mean_d.sum()
    if free_bits <= 0:
        return kl, kl
    return mean_d.clamp_min(float(free_bits)).sum(), kl


__all__ = ["KINDS", "KLSchedule", "kl_objective", "kl_per_dim"]
