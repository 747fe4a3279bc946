"""Losses of the CVAEs and the evaluator, in torch (grasp poses in the camera frame, metres).

Reconstruction: 6-DOF GraspNet's control-point L1 (Mousavian et al. 2019, NVlabs/6dof-graspnet
``control_point_l1_loss``): the L1 distance between each of the 6 control points of the
predicted and the ground-truth grasp (:data:`acbins.conventions.CONTROL_POINTS`), averaged over
the points; here the smaller of that and the distance to the ground truth rolled 180 degrees
about its approach axis (the Panda gripper is symmetric, see
:func:`acbins.gripper.symmetric_control_points`). Plus ``eta`` times KL(q(z) || N(0, I)),
``eta = 0.01`` as in both papers.
"""

from __future__ import annotations

import torch

from acbins.conventions import CONTROL_POINTS
from acbins.model.config import KL_WEIGHT
from acbins.model.klschedule import kl_objective

# the rolled gripper's control points are the original ones with the two fingers swapped
_SYMMETRIC_ORDER = (0, 1, 3, 2, 5, 4)


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """Rotations ``(..., 3, 3)`` of quaternions ``(..., 4)`` (w, x, y, z), normalised first."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    w, x, y, z = q.unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ]  # fmt: skip
    return torch.stack(rows, dim=-1).reshape(*q.shape[:-1], 3, 3)


def control_points(grasps7: torch.Tensor) -> torch.Tensor:
    """The 6 control points ``(..., 6, 3)`` of grasps ``(..., 7)`` (translation, then
    quaternion w, x, y, z), in the grasps' frame, metres."""
    cp = torch.as_tensor(CONTROL_POINTS, dtype=grasps7.dtype, device=grasps7.device)
    R = quat_to_matrix(grasps7[..., 3:7])
    return torch.einsum("...ij,pj->...pi", R, cp) + grasps7[..., None, :3]


def symmetric_l1(pred_cp: torch.Tensor, true_cp: torch.Tensor) -> torch.Tensor:
    """Per-grasp control-point L1 ``(...)``: mean over the 6 points of the L1 distance, the
    minimum over the ground truth and its 180-degree roll about the approach axis.
    ``pred_cp``, ``true_cp``: ``(..., 6, 3)`` metres."""
    direct = (pred_cp - true_cp).abs().sum(-1).mean(-1)
    rolled = (pred_cp - true_cp[..., _SYMMETRIC_ORDER, :]).abs().sum(-1).mean(-1)
    return torch.minimum(direct, rolled)


def kl_divergence(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(mu, exp(logvar)) || N(0, I)) per sample ``(...)``, summed over the latent axis."""
    return -0.5 * (1 + logvar - mu.pow(2) - logvar.exp()).sum(-1)


def masked_mean(x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """Mean of ``x`` over the entries where ``mask`` is true (all when None); 0 if none."""
    if mask is None:
        return x.mean()
    m = mask.to(x.dtype)
    return (x * m).sum() / m.sum().clamp_min(1.0)


def cvae_loss(
    pred7: torch.Tensor,
    true7: torch.Tensor,
    mu: torch.Tensor,
    logvar: torch.Tensor,
    mask: torch.Tensor | None = None,
    kl_weight: float = KL_WEIGHT,
    free_bits: float = 0.0,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """CVAE loss over grasps ``(..., 7)`` (camera frame): mean symmetric control-point L1 plus
    ``kl_weight`` times the mean KL, over the grasps where ``mask (...)`` is true; with
    ``free_bits`` > 0 nats the KL term is per dimension ``max(free_bits, KL_d)``
    (:func:`acbins.model.klschedule.kl_objective`). Returns the loss and its parts (``recon``
    in metres, ``kl`` the true mean KL in nats)."""
    recon = masked_mean(symmetric_l1(control_points(pred7), control_points(true7)), mask)
    objective, kl = kl_objective(mu, logvar, mask, free_bits)
    return recon + kl_weight * objective, {"recon": recon.detach(), "kl": kl.detach()}


def evaluator_loss(
    logits: torch.Tensor, labels: torch.Tensor, mask: torch.Tensor | None = None
) -> torch.Tensor:
    """Binary cross-entropy of success ``logits (...)`` against ``labels (...)`` (1 success),
    averaged over the entries where ``mask`` is true."""
    bce = torch.nn.functional.binary_cross_entropy_with_logits(
        logits, labels.to(logits.dtype), reduction="none"
    )
    return masked_mean(bce, mask)
