"""What ``acbins train --out P`` may write into: a new or empty folder, or an acbins run folder.

A run folder is recognised by what :class:`acbins.model.train.Trainer` writes into it: a
checkpoint ``last.pt``, or a ``config.json`` holding the run's ``train`` and ``model``
sections (a run stopped before its first checkpoint). Any other non-empty folder holds the
user's files and is refused (the trainer would overwrite its ``config.json`` and append to its
``metrics.jsonl``), as is a run folder that is, contains or is inside the store it reads
(:mod:`acbins.outputs`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from acbins.outputs import refuse_foreign_folder, refuse_overlap

RUN_CONFIG = "config.json"
RUN_CHECKPOINT = "last.pt"


def is_run_folder(path: str | Path) -> bool:
    """Whether ``path`` is a folder that an acbins training run wrote (see the module)."""
    p = Path(path)
    if (p / RUN_CHECKPOINT).is_file():
        return True
    try:
        doc = json.loads((p / RUN_CONFIG).read_bytes())
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and isinstance(doc.get("train"), dict) and "model" in doc


def check_run_folder(out: str | Path, store: str | Path) -> None:
    """Refuse (:class:`acbins.outputs.OutputError`) a run folder ``out`` that overlaps the
    ``store`` or that is a non-empty folder but not an acbins run; before anything is written."""
    refuse_overlap(out, [store], what="run folder")
    refuse_foreign_folder(out, is_ours=is_run_folder, what="acbins run folder")


# what a checkpoint's position and model configuration may hold (a tampered or damaged file
# otherwise trains "epoch -4/1" or builds a layer of 1e9 bins)
MODEL_KINDS = ("gonet", "graspnet", "evaluator")
MAX_WIDTH = 1 << 16  # channels of one layer
MAX_LATENT = 4096


def _int_in(v: Any, lo: int, hi: int) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi


def meta_problem(meta: dict[str, Any]) -> str | None:
    """What is out of range in a checkpoint's metadata (``meta``: position, model and bin
    configuration), as ``"<field> is <value>: <why>"``, or None when everything is in range."""
    from acbins.bins import MAX_BINS_PER_AXIS

    for key in ("epoch", "step", "batch_in_epoch"):
        if key in meta and not _int_in(meta[key], 0, 1 << 62):
            return f"{key} is {meta[key]!r}: a position in training is a whole number >= 0"
    best = meta.get("best", 0.0)
    if not isinstance(best, int | float) or isinstance(best, bool) or math.isnan(best):
        return f"best is {best!r}: not a loss"
    mc = meta.get("model_config")
    if not isinstance(mc, dict):
        return f"model_config is {mc!r}: not a model configuration"
    if mc.get("kind") not in MODEL_KINDS:
        return f"model_config.kind is {mc.get('kind')!r}: not one of {', '.join(MODEL_KINDS)}"
    for axis in ("ny", "np"):
        v = mc.get(axis)
        if v is not None and not _int_in(v, 1, MAX_BINS_PER_AXIS):
            return f"model_config.{axis} is {v!r}: bins per axis are 1..{MAX_BINS_PER_AXIS}"
    if "latent" in mc and not _int_in(mc["latent"], 1, MAX_LATENT):
        return f"model_config.latent is {mc['latent']!r}: must be 1..{MAX_LATENT}"
    bb = mc.get("backbone", {})
    if not isinstance(bb, dict):
        return f"model_config.backbone is {bb!r}: not a configuration"
    for key in ("sa1", "sa2"):
        if key in bb:
            level = bb[key]
            ok = isinstance(level, list | tuple) and len(level) == 4
            if ok:
                npoint, r, ns, mlp = level
                ok = (_int_in(npoint, 1, MAX_WIDTH) and _int_in(ns, 1, MAX_WIDTH)
                      and isinstance(r, int | float) and math.isfinite(r) and 0 < r <= 10
                      and isinstance(mlp, list | tuple)
                      and all(_int_in(c, 1, MAX_WIDTH) for c in mlp))
            if not ok:
                return f"model_config.backbone.{key} is {level!r}: not a set-abstraction level"
    for key in ("global_mlp", "fc"):
        if key in bb and not (isinstance(bb[key], list | tuple)
                              and all(_int_in(c, 1, MAX_WIDTH) for c in bb[key])):
            return f"model_config.backbone.{key} is {bb[key]!r}: channels are 1..{MAX_WIDTH}"
    w = bb.get("width", 1.0)
    if not (isinstance(w, int | float) and math.isfinite(w) and 0 < w <= 64):
        return f"model_config.backbone.width is {w!r}: must be a finite number in (0, 64]"
    return None
