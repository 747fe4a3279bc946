"""Deterministic train/test splits (``acbins split``): by object, or by category so that whole
categories stay out of training (the unseen-category test of Acronym-trained models).

Both rank their keys (object ids, or category names) by ``sha256(f"{seed}:{key}")``, so a split
depends only on the seed and the keys, never on the store's order, and adding objects to a
store moves no other object across the split by itself (by object, it may shift the cut).
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from enum import StrEnum
from typing import Literal

import numpy as np

from acbins.curate.errors import CurateError


class SplitBy(StrEnum):
    """What a split holds out: objects, or whole categories (unseen categories)."""

    object = "object"
    category = "category"


By = Literal["object", "category"]
BY: tuple[str, ...] = tuple(b.value for b in SplitBy)


def _rank(keys: Sequence[str], seed: int) -> np.ndarray:
    """Indices of ``keys`` in the order of their seeded hashes (ties broken by the key)."""
    h = [hashlib.sha256(f"{int(seed)}:{k}".encode()).hexdigest() for k in keys]
    return np.array(sorted(range(len(keys)), key=lambda i: (h[i], keys[i])), dtype=np.int64)


def _check_fraction(test: float) -> None:
    if not 0.0 < test < 1.0:
        raise CurateError(f"--test must be a fraction strictly between 0 and 1, got {test}")


def split_by_object(ids: Sequence[str], test: float, seed: int) -> np.ndarray:
    """(O,) ``"train"``/``"test"``: ``round(test * O)`` objects (at least one, and one fewer
    than all) held out, chosen by seeded hash of the id."""
    _check_fraction(test)
    ids = [str(x) for x in ids]
    n = len(ids)
    if n < 2:
        raise CurateError(f"a split needs at least 2 objects, the store has {n}")
    k = min(max(round(test * n), 1), n - 1)
    out = np.full(n, "train", dtype=object)
    out[_rank(ids, seed)[:k]] = "test"
    return out.astype(str)


def split_by_category(categories: Sequence[str], test: float, seed: int) -> np.ndarray:
    """(O,) ``"train"``/``"test"`` with every category wholly on one side. Categories are taken
    in seeded-hash order, each joining the test side when that brings the number of test
    objects closer to ``test * O``; at least one category goes to each side."""
    _check_fraction(test)
    cats = np.asarray([str(c) for c in categories])
    names, sizes = np.unique(cats, return_counts=True)
    if len(names) < 2:
        raise CurateError(
            f"a split by category needs at least 2 categories, the store has "
            f"{names.tolist() or 'none'}"
        )
    target = test * len(cats)
    chosen: list[int] = []
    held = 0
    for c in _rank(names.tolist(), seed):
        if len(chosen) == len(names) - 1:
            break  # leave one category for training
        if not chosen or abs(held + sizes[c] - target) < abs(held - target):
            chosen.append(int(c))
            held += int(sizes[c])
    out = np.where(np.isin(cats, names[chosen]), "test", "train")
    return out.astype(str)


def make_split(
    ids: Sequence[str], categories: Sequence[str], test: float, by: str, seed: int
) -> np.ndarray:
    """The split of ``by`` (``object`` or ``category``)."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        # the same rule (and words) as render's --seed: a seed is a non-negative integer
        raise CurateError(f"--seed: must be greater than or equal to 0 (got {seed!r})")
    if by == "object":
        return split_by_object(ids, test, seed)
    if by == "category":
        return split_by_category(categories, test, seed)
    raise CurateError(f"--by must be one of {BY}, got {by!r}")
