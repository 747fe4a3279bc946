"""Held-out metrics of the grasp CVAEs: in-bin fraction, control-point loss, mean-grasp baselines.

Frames and units: the views' camera frame (OpenCV), centred on each cloud's mean, metres (the
training convention, :mod:`acbins.data`). Grasps are 7-vectors (translation, quaternion w, x, y,
z). Losses are the symmetric control-point L1 of :mod:`acbins.model.losses`, in metres.

* **In-bin fraction**: one prior sample (z ~ N(0, I)) per ground-truth positive of a held-out
  view, asking that positive's bin; the fraction whose approach lands in the asked bin. So the
  asked bins follow where a view's grasps are. A sampler that ignores the bin but draws grasps
  distributed like the view's would score ``sum_b p_b^2`` (``chance``), not exactly ``1/B``.
* **Mean-grasp baselines**: the single constant grasp minimising the loss over the training
  grasps (``mean``), and one such constant per flat bin (``bin_mean``: uses C, not the cloud).
  Fitted by Adam from the chordal mean (mean translation, SVD-projected mean rotation).
* **CVAE losses**: ``recon`` decodes the encoder's posterior mean (the training loss's
  term); ``prior_recon`` decodes z = 0 (the prior's mean), which sees O and C but not G, the
  like-for-like comparison with the constant baselines.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from acbins import se3
from acbins.bins import BinSpec
from acbins.model.cvae import GraspCVAE, unit_quaternion
from acbins.model.losses import control_points, symmetric_l1


def _g7(pose: torch.Tensor) -> torch.Tensor:
    return torch.from_numpy(se3.pose_to_7(pose.numpy().astype(np.float64)).astype(np.float32))


@dataclass
class HeldOutGrasps:
    """Positives of a set of views, flattened: ``g7 (n, 7)``, ``flat (n,)`` bins, ``view (n,)``
    index of the view each came from."""

    g7: torch.Tensor
    flat: torch.Tensor
    view: torch.Tensor


def collect_grasps(dataset: Dataset, batch_size: int = 16) -> HeldOutGrasps:
    """All positives of ``dataset`` (a :class:`acbins.data.ViewDataset` with a bin spec)."""
    g7, flat, view = [], [], []
    n = 0
    for batch in DataLoader(dataset, batch_size=batch_size, shuffle=False):
        m = batch["pos_mask"]
        g7.append(_g7(batch["pos_pose"])[m])
        flat.append(batch["pos_flat"][m])
        view.append((torch.arange(len(m))[:, None] + n).expand_as(m)[m])
        n += len(m)
    return HeldOutGrasps(torch.cat(g7), torch.cat(flat), torch.cat(view))


def chordal_mean(g7: torch.Tensor) -> torch.Tensor:
    """Mean translation and the rotation nearest (Frobenius) the mean rotation matrix: ``(7,)``."""
    R = torch.from_numpy(se3.matrix_from_quat(g7[:, 3:].double().numpy())).mean(0)
    U, _, Vt = torch.linalg.svd(R)
    d = torch.sign(torch.det(U @ Vt))
    Rm = U @ torch.diag(torch.stack([torch.ones_like(d), torch.ones_like(d), d])) @ Vt
    q = torch.from_numpy(se3.quat_from_matrix(Rm.numpy())).float()
    return torch.cat([g7[:, :3].mean(0), q])


def fit_constant_grasps(
    g7: torch.Tensor, groups: torch.Tensor | None = None, n_groups: int = 1, steps: int = 300
) -> torch.Tensor:
    """The constant grasp ``(n_groups, 7)`` of each group (all one group when None) that
    minimises the mean symmetric control-point L1 to that group's grasps ``g7 (n, 7)``.
    A group without grasps gets the overall fit."""
    groups = torch.zeros(len(g7), dtype=torch.long) if groups is None else groups.long()
    init = chordal_mean(g7)
    start = init.repeat(n_groups, 1)
    for k in range(n_groups):
        sel = groups == k
        if sel.any():
            start[k] = chordal_mean(g7[sel])
    param = start.clone().requires_grad_(True)
    opt = torch.optim.Adam([param], lr=3e-3)
    true_cp = control_points(g7)
    for _ in range(steps):
        c = param[groups]
        pred = torch.cat([c[:, :3], unit_quaternion(c[:, 3:])], dim=-1)
        loss = symmetric_l1(control_points(pred), true_cp).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    out = param.detach()
    return torch.cat([out[:, :3], unit_quaternion(out[:, 3:])], dim=-1)


def constant_loss(const7: torch.Tensor, data: HeldOutGrasps, by_bin: bool) -> float:
    """Mean symmetric control-point L1 (m) of predicting ``const7`` (per bin when ``by_bin``)."""
    c = const7[data.flat] if by_bin else const7[:1].expand(len(data.g7), 7)
    return float(symmetric_l1(control_points(c), control_points(data.g7)).mean())


def in_bin(pred7: torch.Tensor, want_flat: torch.Tensor, spec: BinSpec) -> torch.Tensor:
    """Bool ``(...)``: does each predicted grasp's approach (camera frame) lie in ``want_flat``?"""
    R = se3.matrix_from_quat(pred7[..., 3:].detach().cpu().double().numpy())
    return torch.from_numpy(spec.flat_of(R[..., 2]) == want_flat.cpu().numpy())


def chance_in_bin(data: HeldOutGrasps, n_bins: int) -> float:
    """In-bin fraction of a sampler that ignores the asked bin but draws each view's grasps
    from that view's bin distribution: the grasp-weighted mean over views of ``sum_b p_b^2``."""
    counts = torch.zeros(int(data.view.max()) + 1, n_bins)
    counts.index_put_((data.view, data.flat), torch.ones(len(data.flat)), accumulate=True)
    p = counts / counts.sum(1, keepdim=True).clamp_min(1)
    per_view = (p * p).sum(1)
    return float(per_view[data.view].mean())


@torch.no_grad()
def cvae_held_out(
    model: GraspCVAE,
    dataset: Dataset,
    spec: BinSpec,
    *,
    batch_size: int = 16,
    device: torch.device | str = "cpu",
    seed: int = 1,
) -> dict[str, float]:
    """``in_bin`` fraction, ``recon`` (posterior) and ``prior_recon`` (z = 0) losses (m) of
    ``model`` over the positives of ``dataset``'s views (see the module docstring); seeded."""
    model.eval()
    gen = torch.Generator(device=device).manual_seed(seed)
    hits = total = 0
    rec, prior = [], []
    for batch in DataLoader(dataset, batch_size=batch_size, shuffle=False):
        xyz = batch["points"].to(device)
        mask = batch["pos_mask"].to(device)
        g7 = _g7(batch["pos_pose"]).to(device)
        labels = batch["pos_bin"].to(device) if model.spec is not None else None
        pred = model.sample(xyz, mask.shape[1], labels, generator=gen)
        ok = in_bin(pred, batch["pos_flat"], spec).to(device)
        hits, total = hits + int((ok & mask).sum()), total + int(mask.sum())
        mu, _ = model.encode(xyz, g7, labels)
        true_cp = control_points(g7)
        rec.append(symmetric_l1(control_points(model.decode(xyz, mu, labels)), true_cp)[mask])
        zero = model.decode(xyz, torch.zeros_like(mu), labels)
        prior.append(symmetric_l1(control_points(zero), true_cp)[mask])
    return {
        "in_bin": hits / max(total, 1),
        "recon": float(torch.cat(rec).mean()),
        "prior_recon": float(torch.cat(prior).mean()),
        "grasps": float(total),
    }


def mean_grasp_baselines(
    train: HeldOutGrasps, test: HeldOutGrasps, n_bins: int
) -> dict[str, float]:
    """Held-out losses (m) of the constant grasp and of the per-bin constant grasps fitted on
    ``train``, and the ``chance`` in-bin fraction of ``test``."""
    overall = fit_constant_grasps(train.g7)
    per_bin = fit_constant_grasps(train.g7, train.flat, n_bins)
    fallback = train.flat.bincount(minlength=n_bins) == 0
    per_bin[fallback] = overall[0]
    return {
        "mean_grasp": constant_loss(overall, test, by_bin=False),
        "bin_mean_grasp": constant_loss(per_bin, test, by_bin=True),
        "chance_in_bin": chance_in_bin(test, n_bins),
    }


__all__ = [
    "HeldOutGrasps",
    "chance_in_bin",
    "chordal_mean",
    "collect_grasps",
    "constant_loss",
    "cvae_held_out",
    "fit_constant_grasps",
    "in_bin",
    "mean_grasp_baselines",
]
