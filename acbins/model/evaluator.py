"""The grasp evaluator (6-DOF GraspNet's discriminator): success logits of grasps given a cloud.

Input (6-DOF GraspNet, Mousavian et al. 2019): the object's points plus the grasp's 6 control
points (:data:`acbins.conventions.CONTROL_POINTS`), one point-wise binary feature telling them
apart (1 on the gripper's points), through PointNet++; trained with binary cross-entropy
(:func:`acbins.model.losses.evaluator_loss`). Camera frame, cloud centred on its mean, metres;
grasps are translation then quaternion w, x, y, z.

``grasp_frame=True`` (preset ``cpu-small``; a deviation from 6-DOF GraspNet, which feeds the
union in the camera frame) expresses the union in each grasp's own frame, ``R^T (p - t)``: the
gripper's points are then the same for every grasp and the object's points say where the object
lies relative to the fingers. Measured on the built-in data (docs/evaluation/README.md): in the
camera frame the small CPU network never left the class prior (every score 0.38 after 15 min);
in the grasp frame it learns.
"""

from __future__ import annotations

import torch
from torch import nn

from acbins.conventions import CONTROL_POINTS
from acbins.model.losses import control_points, quat_to_matrix
from acbins.model.pointnet2 import PointNet2, PointNet2Config


class GraspEvaluator(nn.Module):
    """Success logit of grasps given the object's cloud (see the module docstring).

    ``forward(xyz (B, N, 3), grasps7 (B, K, 7)) -> logits (B, K)``; each grasp gets its own
    cloud of ``N + 6`` points, so sampling and neighbourhoods are per grasp.
    """

    def __init__(self, backbone: PointNet2Config | None = None, grasp_frame: bool = False) -> None:
        super().__init__()
        self.backbone = PointNet2(1, backbone or PointNet2Config())
        self.head = nn.Linear(self.backbone.out_dim, 1)
        self.grasp_frame = grasp_frame

    def forward(self, xyz: torch.Tensor, grasps7: torch.Tensor) -> torch.Tensor:
        B, N, _ = xyz.shape
        K = grasps7.shape[1]
        if self.grasp_frame:
            R = quat_to_matrix(grasps7[..., 3:7])  # (B, K, 3, 3)
            rel = xyz[:, None] - grasps7[:, :, None, :3]  # (B, K, N, 3)
            obj = torch.einsum("bkji,bknj->bkni", R, rel)  # R^T (p - t)
            cp = torch.as_tensor(CONTROL_POINTS, dtype=xyz.dtype, device=xyz.device)
            cp = cp.expand(B, K, 6, 3)
        else:
            obj = xyz[:, None].expand(B, K, N, 3)
            cp = control_points(grasps7)  # (B, K, 6, 3)
        pts = torch.cat([obj, cp], dim=2).reshape(B * K, N + 6, 3)
        flag = torch.zeros(N + 6, 1, dtype=xyz.dtype, device=xyz.device)
        flag[N:] = 1.0
        feats = flag.expand(B * K, 1, N + 6, 1)
        h = self.backbone(pts, feats)  # (B*K, 1, out)
        return self.head(h).reshape(B, K)
