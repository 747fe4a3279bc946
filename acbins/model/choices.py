"""The named choices of ``acbins train`` (here without torch, so that the CLI lists them in
``--help`` without importing it, and :mod:`acbins.model.klschedule` and
:mod:`acbins.model.config` both read them)."""

from __future__ import annotations

from enum import StrEnum


class KLScheduleKind(StrEnum):
    """How the KL weight moves over training (:mod:`acbins.model.klschedule`)."""

    constant = "constant"
    warmup = "warmup"
    cyclical = "cyclical"


class SelectBy(StrEnum):
    """What ``best.pt`` is chosen by: the validation loss, the held-out sampling AUC, or
    ``auto`` (the AUC for a CVAE with a sample monitor, else the loss)."""

    auto = "auto"
    loss = "loss"
    sample_auc = "sample_auc"
