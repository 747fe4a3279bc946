"""Agreement between predicted and reference grasp labels (for ``acbins check-labels``).

Pure functions over bool arrays: the confusion matrix of one object, and the sum of those over
objects. Positive means "the grasp succeeds". Rates whose denominator is zero (precision when
nothing was predicted positive, recall when no reference positive exists, any rate of an empty
set) are NaN as floats and ``None`` in :meth:`Confusion.as_dict`, never a made-up 0 or 1.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np


def _ratio(num: int, den: int) -> float:
    return num / den if den else math.nan


def _jsonable(x: float) -> float | None:
    return None if math.isnan(x) else x


@dataclass(frozen=True)
class Confusion:
    """Confusion matrix of bool labels: true/false positives, false/true negatives."""

    tp: int = 0
    fp: int = 0
    fn: int = 0
    tn: int = 0

    def __add__(self, other: Confusion) -> Confusion:
        if not isinstance(other, Confusion):
            return NotImplemented
        return Confusion(
            self.tp + other.tp, self.fp + other.fp, self.fn + other.fn, self.tn + other.tn
        )

    @property
    def n(self) -> int:
        return self.tp + self.fp + self.fn + self.tn

    @property
    def accuracy(self) -> float:
        """(tp + tn) / n; NaN when empty."""
        return _ratio(self.tp + self.tn, self.n)

    @property
    def precision(self) -> float:
        """tp / (tp + fp); NaN when nothing was predicted positive."""
        return _ratio(self.tp, self.tp + self.fp)

    @property
    def recall(self) -> float:
        """tp / (tp + fn); NaN when the reference has no positives."""
        return _ratio(self.tp, self.tp + self.fn)

    @property
    def reference_positive_rate(self) -> float:
        """Share of reference positives: the accuracy of always answering "success"."""
        return _ratio(self.tp + self.fn, self.n)

    @property
    def predicted_positive_rate(self) -> float:
        return _ratio(self.tp + self.fp, self.n)

    @property
    def specificity(self) -> float:
        """tn / (tn + fp): recall on the reference's failures; NaN when there are none."""
        return _ratio(self.tn, self.tn + self.fp)

    @property
    def balanced_accuracy(self) -> float:
        """Mean of the recalls on reference successes and failures (0.5 for any constant
        guess); NaN unless the reference has both."""
        return (self.recall + self.specificity) / 2

    @property
    def kappa(self) -> float:
        """Cohen's kappa: agreement beyond what the two label rates give by chance,
        ``(p_o - p_e) / (1 - p_e)``; NaN when empty or when chance agreement is 1."""
        n = self.n
        if n == 0:
            return math.nan
        p_o = (self.tp + self.tn) / n
        p_e = ((self.tp + self.fp) * (self.tp + self.fn)
               + (self.fn + self.tn) * (self.fp + self.tn)) / n**2
        return _ratio(p_o - p_e, 1 - p_e) if p_e != 1 else math.nan

    def as_dict(self) -> dict:
        """Counts and rates, JSON-serialisable (``None`` for an undefined rate)."""
        return {
            "tp": self.tp,
            "fp": self.fp,
            "fn": self.fn,
            "tn": self.tn,
            "n": self.n,
            "accuracy": _jsonable(self.accuracy),
            "precision": _jsonable(self.precision),
            "recall": _jsonable(self.recall),
            "reference_positive_rate": _jsonable(self.reference_positive_rate),
            "predicted_positive_rate": _jsonable(self.predicted_positive_rate),
            "specificity": _jsonable(self.specificity),
            "balanced_accuracy": _jsonable(self.balanced_accuracy),
            "kappa": _jsonable(self.kappa),
        }


def _as_labels(x: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(x)
    if a.ndim != 1:
        raise ValueError(f"{name} labels must be 1-D, got shape {a.shape}")
    if a.dtype == bool:
        return a
    if a.size and not (np.issubdtype(a.dtype, np.number) and np.isin(a, (0, 1)).all()):
        raise ValueError(f"{name} labels must be bool or 0/1, got values other than 0 and 1")
    return a.astype(bool)


def confusion(predicted: np.ndarray, reference: np.ndarray) -> Confusion:
    """Confusion matrix of ``predicted`` against ``reference`` labels, both ``(G,)`` bool (or
    0/1 integers, as Acronym stores ``object_in_gripper``)."""
    p = _as_labels(predicted, "predicted")
    r = _as_labels(reference, "reference")
    if p.shape != r.shape:
        raise ValueError(f"predicted {p.shape} and reference {r.shape} labels differ in length")
    return Confusion(
        tp=int(np.count_nonzero(p & r)),
        fp=int(np.count_nonzero(p & ~r)),
        fn=int(np.count_nonzero(~p & r)),
        tn=int(np.count_nonzero(~p & ~r)),
    )


@dataclass(frozen=True)
class Agreement:
    """Per-object confusion matrices (in the order given) and their sum, ``overall``."""

    per_object: dict[str, Confusion] = field(default_factory=dict)

    @property
    def overall(self) -> Confusion:
        return sum(self.per_object.values(), Confusion())

    def as_dict(self) -> dict:
        """``{"overall": {...}, "per_object": {id: {...}}}``, JSON-serialisable."""
        return {
            "overall": self.overall.as_dict(),
            "per_object": {k: v.as_dict() for k, v in self.per_object.items()},
        }


def agreement(
    labels: Mapping[str, tuple[np.ndarray, np.ndarray]]
    | Iterable[tuple[str, np.ndarray, np.ndarray]],
) -> Agreement:
    """Agreement over objects: ``labels`` maps an object id to ``(predicted, reference)``, or
    is an iterable of ``(id, predicted, reference)``. An id given twice is an error."""
    items = ((k, p, r) for k, (p, r) in labels.items()) if isinstance(labels, Mapping) else labels
    per: dict[str, Confusion] = {}
    for key, pred, ref in items:
        k = str(key)
        if k in per:
            raise ValueError(f"object {k!r} given twice")
        per[k] = confusion(pred, ref)
    return Agreement(per)
