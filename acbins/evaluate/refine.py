"""Refining sampled grasps with the evaluator (6-DOF GraspNet's refinement, optional).

6-DOF GraspNet improves each sample with its evaluator for a fixed number of iterations
(REFERENCES.md): either gradient steps on the grasp's translation and rotation that raise the
predicted success, each step capped (translation at about 1 cm), or Metropolis-Hastings on
perturbed grasps. Both here, applied identically to every sampler's kept samples
(``acbins evaluate --refine-steps N --refine gradient|metropolis``).

Frames and units: grasps are 7-vectors (translation in metres, unit quaternion w, x, y, z) in
the evaluator's frame, the view's camera frame centred on the resampled cloud's mean
(:func:`evaluator_logits` builds that function and undoes the shift); rotations are applied on
the left, ``R' = exp([w]) R``, with ``w`` a rotation vector in radians in that frame.

* **gradient**: ``(dt, w) = grad log sigmoid(logit)``, then scaled by ``min(1, 0.01 m / |dt|)``
  (6-DOF GraspNet's 1 cm cap) and ``w`` capped at :data:`MAX_ROTATION_STEP`.
* **metropolis**: a proposal ``t + N(0, sigma_t)``, ``exp([N(0, sigma_r)]) R``, accepted with
  probability ``min(1, p'/p)`` (``p`` the evaluator's success probability); seeded.

Which sampler's refined grasps are kept: the evaluation keeps a refined sample only while it
stays in the bin(s) its method asked (GoNet's own bin; GraspNet filtered: any asked bin); a
refined sample that leaves is dropped, not projected back.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from acbins.evaluate.choices import METHODS

MAX_TRANSLATION_STEP = 0.01  # m per gradient step (6-DOF GraspNet)
MAX_ROTATION_STEP = 0.1  # rad per gradient step
METROPOLIS_SIGMA = (0.005, 0.05)  # m, rad: proposal spreads

LogitFn = Callable[[torch.Tensor], torch.Tensor]  # (M, 7) grasps -> (M,) success logits


def quat_from_rotvec(w: torch.Tensor) -> torch.Tensor:
    """Unit quaternions ``(..., 4)`` (w, x, y, z) of rotation vectors ``(..., 3)`` (radians),
    smooth at 0 (differentiable there)."""
    theta2 = (w * w).sum(-1, keepdim=True)
    theta = theta2.clamp_min(1e-24).sqrt()
    small = theta2 < 1e-8
    half_sinc = torch.where(small, 0.5 - theta2 / 48.0, torch.sin(theta / 2) / theta)
    cos = torch.where(small, 1.0 - theta2 / 8.0, torch.cos(theta / 2))
    return torch.cat([cos, half_sinc * w], dim=-1)


def quat_multiply(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product ``a b`` of quaternions ``(..., 4)`` (w, x, y, z)."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], dim=-1)  # fmt: skip


def perturb(g7: torch.Tensor, dt: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """Grasps ``(M, 7)`` moved by ``dt (M, 3)`` and rotated by ``exp([w]) (M, 3)`` (left)."""
    q = quat_multiply(quat_from_rotvec(w), g7[:, 3:7])
    q = q / q.norm(dim=-1, keepdim=True)
    q = torch.where(q[:, :1] < 0, -q, q)
    return torch.cat([g7[:, :3] + dt, q], dim=-1)


def refine_gradient(logits: LogitFn, g7: torch.Tensor, steps: int) -> torch.Tensor:
    """``steps`` capped gradient-ascent steps of ``log sigmoid(logits)`` (module docstring)."""
    x = g7.detach().clone()
    for _ in range(int(steps)):
        dt = torch.zeros_like(x[:, :3], requires_grad=True)
        w = torch.zeros_like(x[:, :3], requires_grad=True)
        with torch.enable_grad():
            obj = torch.nn.functional.logsigmoid(logits(perturb(x, dt, w))).sum()
            gt, gw = torch.autograd.grad(obj, (dt, w))
        norm = gt.norm(dim=-1, keepdim=True)
        gt = gt * torch.clamp(MAX_TRANSLATION_STEP / norm.clamp_min(1e-12), max=1.0)
        wn = gw.norm(dim=-1, keepdim=True)
        gw = gw * torch.clamp(MAX_ROTATION_STEP / wn.clamp_min(1e-12), max=1.0)
        x = perturb(x, gt, gw).detach()
    return x


@torch.no_grad()
def refine_metropolis(logits: LogitFn, g7: torch.Tensor, steps: int,
                      generator: torch.Generator) -> torch.Tensor:  # fmt: skip
    """``steps`` Metropolis-Hastings moves on the evaluator's success probability."""
    x = g7.detach().clone()
    p = torch.sigmoid(logits(x))
    st, sr = METROPOLIS_SIGMA
    for _ in range(int(steps)):
        dt = torch.randn(x[:, :3].shape, generator=generator, device=x.device) * st
        w = torch.randn(x[:, :3].shape, generator=generator, device=x.device) * sr
        y = perturb(x, dt, w)
        py = torch.sigmoid(logits(y))
        u = torch.rand(p.shape, generator=generator, device=x.device)
        accept = u * p <= py  # u < p'/p without dividing by p
        x = torch.where(accept[:, None], y, x)
        p = torch.where(accept, py, p)
    return x


def evaluator_logits(evaluator, points: np.ndarray, seed: int = 0,
                     chunk: int = 64) -> tuple[LogitFn, np.ndarray]:  # fmt: skip
    """The evaluator run's logit function on centred grasps for the camera-frame cloud
    ``points``, and the centring shift ``(3,)`` (the cloud resampled and centred as
    :func:`acbins.model.sample.score_grasps` does, with the same seed)."""
    from acbins.model.sample import resample

    model = evaluator.model
    rng = np.random.default_rng(seed)
    cloud = resample(np.asarray(points, dtype=np.float64), evaluator.n_points, rng)
    shift = cloud.mean(axis=0)
    device = next(model.parameters()).device
    xyz = torch.from_numpy((cloud - shift).astype(np.float32))[None].to(device)

    def fn(g7: torch.Tensor) -> torch.Tensor:
        return torch.cat([model(xyz, g7[None, s : s + chunk])[0]
                          for s in range(0, len(g7), chunk)])  # fmt: skip

    return fn, shift


def refine_poses(evaluator, points: np.ndarray, poses: np.ndarray, steps: int,
                 method: str = "gradient", seed: int = 0) -> np.ndarray:  # fmt: skip
    """Camera-frame poses ``(M, 4, 4)`` refined by the evaluator run for the view's cloud."""
    from acbins import se3

    if method not in METHODS:
        raise ValueError(f"refinement must be one of {', '.join(METHODS)}, got {method!r}")
    poses = np.asarray(poses, dtype=np.float64)
    if len(poses) == 0 or steps <= 0:
        return poses.copy()
    fn, shift = evaluator_logits(evaluator, points, seed)
    evaluator.model.eval()
    g7 = se3.pose_to_7(poses)
    g7[:, :3] -= shift
    device = next(evaluator.model.parameters()).device
    x = torch.from_numpy(g7.astype(np.float32)).to(device)
    if method == "gradient":
        out = refine_gradient(fn, x, steps)
    else:
        gen = torch.Generator(device=device).manual_seed(int(seed))
        out = refine_metropolis(fn, x, steps, gen)
    r7 = out.cpu().double().numpy()
    r7[:, :3] += shift
    return se3.pose_from_7(r7)


__all__ = [
    "MAX_ROTATION_STEP",
    "MAX_TRANSLATION_STEP",
    "METHODS",
    "evaluator_logits",
    "perturb",
    "quat_from_rotvec",
    "quat_multiply",
    "refine_gradient",
    "refine_metropolis",
    "refine_poses",
]
