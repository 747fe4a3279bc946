"""The named choices of ``acbins evaluate`` (here without torch, so that the CLI lists them in
``--help`` without importing it): the refinement of :mod:`acbins.evaluate.refine`."""

from __future__ import annotations

from enum import StrEnum


class RefineMethod(StrEnum):
    """``--refine``: capped gradient steps on the evaluator's logit, or Metropolis proposals."""

    gradient = "gradient"
    metropolis = "metropolis"


METHODS: tuple[str, ...] = tuple(m.value for m in RefineMethod)
