"""Held-out monitors of a grasp CVAE's latent, recorded after every epoch (``metrics.jsonl``).

On a fixed batch of held-out views (:func:`monitor_batch`: chosen once per run, the same every
epoch), in the views' centred camera frame (metres, as in training):

* **latent usage** (:func:`latent_usage`): the KL of each latent dimension averaged over the
  views' successful grasps (nats), and the *active units*: dimensions whose posterior mean
  varies over the data, ``Var_x(E_q[z_d]) > 0.01`` (Burda et al. 2016). A collapsed posterior
  has KL ~0 and no active unit.
* **spread within one bin** (:func:`bin_spread`): per view, ``n`` prior samples asking one bin
  (the bin holding most of the view's successful grasps; GraspNet: unconditioned); the RMS
  distance of their translations to their mean (cm) and the mean angle between their approach
  directions and the mean approach (degrees), averaged over the views. A sampler that decodes
  the per-bin mean grasp spreads ~0.

The sampling monitor judged by the oracle (coverage, success, success-coverage AUC on fixed
views) is :mod:`acbins.model.heldout` (with the paper's metrics, :mod:`acbins.model.grasp_metrics`).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch.utils.data import Dataset, default_collate

from acbins.model.cvae import GraspCVAE
from acbins.model.klschedule import kl_per_dim
from acbins.model.losses import quat_to_matrix
from acbins.seeds import Stream, rng_for

ACTIVE_VARIANCE = 0.01  # Burda et al. 2016's threshold on Var_x(E_q[z_d])


def monitor_items(objects: np.ndarray, n_views: int, seed: int) -> np.ndarray:
    """Indices of up to ``n_views`` items, one per object first (objects in a seeded order),
    then a second view per object, ...: ``objects (M,)`` is each item's object."""
    objects = np.asarray(objects)
    rng = rng_for(Stream.MONITOR_VIEWS, seed)
    order = rng.permutation(len(objects))
    # rank of each item among its object's items (in the seeded order), then by that rank
    seen: dict[int, int] = {}
    rank = np.empty(len(order), dtype=np.int64)
    for k, i in enumerate(order.tolist()):
        o = int(objects[i])
        rank[k] = seen.get(o, 0)
        seen[o] = rank[k] + 1
    return order[np.argsort(rank, kind="stable")][: int(n_views)]


def monitor_batch(dataset: Dataset, n_views: int, seed: int) -> dict[str, torch.Tensor]:
    """A fixed batch of ``n_views`` items of ``dataset`` (a held-out
    :class:`acbins.data.ViewDataset`), drawn at its current epoch (keep it at 0)."""
    idx = monitor_items(dataset.item_objects, n_views, seed)
    return default_collate([dataset[int(i)] for i in idx])


@torch.no_grad()
def latent_usage(
    model: GraspCVAE, batch: dict[str, torch.Tensor], device: torch.device | str = "cpu"
) -> dict[str, object]:
    """``kl_per_dim`` (list, nats), ``kl`` (their sum), ``active_units`` (count) and
    ``mu_variance`` (list) over the positives of ``batch``."""
    from acbins.model.metrics import _g7  # the training conversion of poses to 7-vectors

    model.eval()
    xyz = batch["points"].to(device)
    mask = batch["pos_mask"].to(device)
    g7 = _g7(batch["pos_pose"]).to(device)
    labels = batch["pos_bin"].to(device) if model.spec is not None else None
    mu, logvar = model.encode(xyz, g7, labels)
    mu, logvar = mu[mask], logvar[mask]  # (n, D)
    per = kl_per_dim(mu, logvar).mean(0)
    var = mu.var(0, unbiased=False) if len(mu) > 1 else torch.zeros_like(per)
    return {
        "kl_per_dim": [float(x) for x in per],
        "kl": float(per.sum()),
        "active_units": int((var > ACTIVE_VARIANCE).sum()),
        "mu_variance": [float(x) for x in var],
    }


def approach_spread_deg(R: torch.Tensor) -> float:
    """Mean angle (degrees) between the approach axes (+z, third column) of rotations
    ``(n, 3, 3)`` and their mean direction; 0 for one or identical approaches."""
    a = R[:, :, 2].double()
    m = a.mean(0)
    if float(m.norm()) < 1e-12:
        return 180.0 / 2  # directions cancel out: as spread as they come
    m = m / m.norm()
    cos = (a @ m).clamp(-1.0, 1.0)
    return float(torch.rad2deg(torch.arccos(cos)).mean())


@torch.no_grad()
def bin_spread(
    model: GraspCVAE,
    batch: dict[str, torch.Tensor],
    n: int = 32,
    device: torch.device | str = "cpu",
    seed: int = 0,
) -> dict[str, float]:
    """``spread_cm`` and ``spread_deg`` of ``n`` prior samples per view in one bin (see the
    module docstring), averaged over the views of ``batch``; seeded, so epochs compare."""
    model.eval()
    xyz = batch["points"].to(device)
    B = xyz.shape[0]
    labels = None
    if model.spec is not None:
        best = batch["bin_counts"].argmax(1)  # (B,) flat bin with most successful grasps
        ny = model.spec.ny
        one = torch.stack([best // ny, best % ny], -1)  # [c_pitch, c_yaw]
        labels = one[:, None, :].expand(B, n, 2).to(device)
    gen = torch.Generator(device=device).manual_seed(int(seed))
    g7 = model.sample(xyz, n, labels, generator=gen)  # (B, n, 7)
    cm, deg = [], []
    for b in range(B):
        t = g7[b, :, :3].double()
        cm.append(100.0 * float((t - t.mean(0)).norm(dim=-1).pow(2).mean().sqrt()))
        deg.append(approach_spread_deg(quat_to_matrix(g7[b, :, 3:7])))
    return {
        "spread_cm": float(np.mean(cm)) if cm else math.nan,
        "spread_deg": float(np.mean(deg)) if deg else math.nan,
    }


__all__ = [
    "ACTIVE_VARIANCE",
    "approach_spread_deg",
    "bin_spread",
    "latent_usage",
    "monitor_batch",
    "monitor_items",
]
