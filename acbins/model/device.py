"""The torch device a run trains on."""

from __future__ import annotations

import torch

from acbins.model.config import TrainError


def resolve_device(device: str) -> torch.device:
    """``auto`` -> CUDA when available, else CPU."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise TrainError("--device cuda asked, but torch sees no CUDA device")
    return torch.device(device)
