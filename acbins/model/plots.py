"""Pictures of a training run: the losses and held-out monitors of its ``metrics.jsonl``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np


def read_metrics(path: str | Path) -> list[dict[str, Any]]:
    """The records of a ``metrics.jsonl``."""
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


def plot_metrics(metrics: str | Path, png: str | Path) -> None:
    """Training loss per step and validation loss per epoch against steps, with the held-out
    mean-grasp baselines as lines; for the CVAEs a second panel with the held-out in-bin
    fraction and its chance level. Written to ``png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_metrics(metrics)
    steps = [r for r in rows if r["kind"] == "step"]
    epochs = [r for r in rows if r["kind"] in ("epoch", "stop")]  # every validation
    base = next((r for r in rows if r["kind"] == "baseline"), None)
    in_bin = [r for r in epochs if "val_in_bin" in r]
    fig, axes = plt.subplots(1, 2 if in_bin else 1, figsize=(11 if in_bin else 6, 4))
    ax = axes[0] if in_bin else axes
    ax.plot([r["step"] for r in steps], [r["loss"] for r in steps], lw=0.4, alpha=0.4,
            label="train (step)")  # fmt: skip
    w = min(50, len(steps))
    if w > 1:  # the per-step loss is noisy: its running mean shows the trend
        smooth = np.convolve([r["loss"] for r in steps], np.ones(w) / w, mode="valid")
        ax.plot([r["step"] for r in steps[w - 1 :]], smooth, lw=1, label=f"train (mean of {w})")
    if epochs:
        x = [r["step"] for r in epochs]
        ax.plot(x, [r["val_loss"] for r in epochs], "o-", ms=2, label="val loss (epoch)")
        if "val_prior_recon" in epochs[0]:
            pr = [r["val_prior_recon"] for r in epochs]
            ax.plot(x, pr, "s-", ms=2, label="val control-point loss, z = 0")
    if base is not None:
        ax.axhline(base["mean_grasp"], color="k", ls="--", lw=1, label="mean grasp (held out)")
        ax.axhline(base["bin_mean_grasp"], color="gray", ls=":", lw=1, label="per-bin mean grasp")
    ax.set_xlabel("step")
    ax.set_ylabel("loss (m; train/val add KL)")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    if in_bin:
        ax2 = axes[1]
        ax2.plot([r["step"] for r in in_bin], [r["val_in_bin"] for r in in_bin], "o-", ms=2,
                 label="in asked bin (held-out objects)")  # fmt: skip
        if base is not None:
            ax2.axhline(base["chance_in_bin"], color="gray", ls=":", lw=1, label="chance")
        ax2.set_ylim(0, 1.02)
        ax2.set_xlabel("step")
        ax2.set_ylabel("fraction of samples")
        ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)
