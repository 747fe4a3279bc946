"""The model sizes a run can start from (:data:`PRESETS`), the settings a preset gives a
run (:func:`preset_config`, GoNet's KL defaults :data:`GONET_KL`) and the one-line summary
of a run's settings (:func:`defaults_text`)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from acbins.bins import BinSpec
from acbins.model.config import TrainConfig, TrainError
from acbins.model.cvae import ModelConfig
from acbins.model.pointnet2 import PointNet2Config


@dataclass(frozen=True)
class Preset:
    """A named model size with the training settings it was measured with."""

    backbone: PointNet2Config
    copies_head: bool  # the per-copy features also into the FC heads (cvae.py: a deviation)
    lr: float
    batch_size: int
    grasps: int
    about: str
    grasp_frame: bool = False  # the evaluator's input in each grasp's frame (a deviation)
    # The evaluator has no path from its input to its head other than PointNet++: without
    # BatchNorm, the small net's logits hardly varied with the input (0.0418 +- 0.0002 at init)
    # and it never left the class prior; with it, it learns (docs/evaluation/README.md).
    evaluator_norm: bool | None = None  # None: the backbone's own setting

    def model_config(self, kind: str, spec: BinSpec | None, width: float | None) -> ModelConfig:
        bb = self.backbone if width is None else replace(self.backbone, width=float(width))
        if kind == "evaluator" and self.evaluator_norm is not None:
            bb = replace(bb, norm=self.evaluator_norm)
        return ModelConfig(
            kind, None if spec is None else spec.ny, None if spec is None else spec.np,
            backbone=bb, copies_head=self.copies_head and kind != "evaluator",
            grasp_frame=self.grasp_frame and kind == "evaluator",
        )  # fmt: skip


PRESETS: dict[str, Preset] = {
    "paper": Preset(PointNet2Config(), False, 2e-4, 8, 64, "6-DOF GraspNet's sizes"),
    # measured on 1 CPU core (docs/learning.md): ~1,000 grasps/s, vs ~40 at paper size x 0.125
    "cpu-small": Preset(
        PointNet2Config(
            sa1=(32, 0.04, 16, (64, 64, 128)), sa2=(8, 0.08, 16, (128, 128, 256)), width=0.25,
            norm=False,
        ),
        True, 1e-3, 8, 16,
        "SA 32/16 and 8/16 centres/neighbours, width 0.25, no BatchNorm, copies into the heads"
        ", evaluator in the grasp frame with BatchNorm",
        grasp_frame=True,
        evaluator_norm=True,
    ),
}  # fmt: skip


# GoNet's KL defaults since issue 13's run (docs/evaluation/issue13): on 30 held-out objects,
# 3 seeds, coverage 31.6% vs 8.2% and AUC +0.12 over the papers' constant 0.01, which
# collapsed the posterior, at 98.8% in bin. GraspNet keeps the papers' constant weight.
GONET_KL: dict[str, Any] = {"kl_schedule": "warmup", "kl_warmup": 1000, "free_bits": 0.5}


def preset_config(preset: str = "paper", **given: Any) -> TrainConfig:
    """A :class:`TrainConfig` with ``preset``'s lr, views per step, grasps per view and width
    (and, for GoNet, :data:`GONET_KL`), overridden by the ``given`` settings that are not
    None."""
    if preset not in PRESETS:
        raise TrainError(f"unknown preset {preset!r}: {', '.join(PRESETS)}")
    p = PRESETS[preset]
    base: dict[str, Any] = {
        "lr": p.lr, "batch_size": p.batch_size, "grasps": p.grasps, "width": p.backbone.width
    }  # fmt: skip
    if given.get("model", "gonet") == "gonet":
        base.update(GONET_KL)
    base.update({k: v for k, v in given.items() if v is not None})
    return TrainConfig(preset=preset, **base)


def defaults_text(cfg: TrainConfig) -> str:
    """The settings a run starts with, one line (printed at start)."""
    return (
        f"{cfg.model}: Adam lr {cfg.lr:g}, {cfg.grasps} grasps/view, {cfg.batch_size} views/step, "
        + cfg.kl.describe()
        + f", points {cfg.point_order}, best.pt by {cfg.select}, bins {cfg.spec.name}, preset "
        f"{cfg.preset}, width "
        f"{PRESETS[cfg.preset].backbone.width if cfg.width is None else cfg.width:g}, "
        f"{cfg.epochs} epochs, seed {cfg.seed}"
    )
