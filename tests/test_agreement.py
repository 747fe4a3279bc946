"""Agreement of predicted and reference labels: confusion matrices and rates."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acbins.grasps.agreement import Agreement, Confusion, agreement, confusion


def test_confusion_counts_a_known_case():
    pred = np.array([1, 1, 0, 0, 1, 0], dtype=bool)
    ref = np.array([1, 0, 1, 0, 1, 0], dtype=bool)
    c = confusion(pred, ref)
    assert (c.tp, c.fp, c.fn, c.tn) == (2, 1, 1, 2)
    assert c.n == 6
    assert c.accuracy == pytest.approx(4 / 6)
    assert c.precision == pytest.approx(2 / 3)
    assert c.recall == pytest.approx(2 / 3)
    assert c.reference_positive_rate == pytest.approx(0.5)
    assert c.predicted_positive_rate == pytest.approx(0.5)


def test_integer_labels_as_acronym_stores_them():
    c = confusion(np.array([True, False]), np.array([1, 0], dtype=np.int64))
    assert (c.tp, c.tn) == (1, 1)


def test_undefined_rates_are_nan_and_none():
    nothing_predicted = confusion(np.zeros(3, bool), np.array([True, False, False]))
    assert math.isnan(nothing_predicted.precision)
    assert nothing_predicted.recall == 0.0
    no_positives = confusion(np.array([True, False]), np.zeros(2, bool))
    assert math.isnan(no_positives.recall)
    assert no_positives.precision == 0.0
    empty = confusion(np.zeros(0, bool), np.zeros(0, bool))
    assert empty.n == 0 and math.isnan(empty.accuracy)
    d = empty.as_dict()
    assert d["accuracy"] is None and d["precision"] is None and d["recall"] is None
    json.dumps(d)  # JSON-serialisable: no NaN


def test_bad_labels_are_rejected():
    with pytest.raises(ValueError, match="differ"):
        confusion(np.zeros(3, bool), np.zeros(4, bool))
    with pytest.raises(ValueError, match="0/1"):
        confusion(np.array([0, 2]), np.array([0, 1]))
    with pytest.raises(ValueError, match="0/1"):
        confusion(np.array([0.5, 1.0]), np.array([0, 1]))
    with pytest.raises(ValueError, match="1-D"):
        confusion(np.zeros((2, 2), bool), np.zeros((2, 2), bool))


def test_overall_is_the_sum_of_the_objects():
    a = (np.array([1, 1, 0], bool), np.array([1, 0, 0], bool))
    b = (np.array([0, 1], bool), np.array([1, 1], bool))
    agr = agreement({"mug": a, "bowl": b})
    assert isinstance(agr, Agreement)
    assert list(agr.per_object) == ["mug", "bowl"]
    assert agr.overall == Confusion(tp=2, fp=1, fn=1, tn=1)
    d = agr.as_dict()
    assert d["overall"]["n"] == 5 and d["per_object"]["bowl"]["recall"] == 0.5
    json.dumps(d)
    # the same from an iterable of triples; a repeated id is an error
    assert agreement([("mug", *a), ("bowl", *b)]) == agr
    with pytest.raises(ValueError, match="twice"):
        agreement([("mug", *a), ("mug", *b)])
    assert agreement({}).overall == Confusion()


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.booleans()), max_size=60))
def test_rates_match_their_definitions(pairs):
    arr = np.array(pairs, dtype=bool).reshape(-1, 2)
    pred, ref = arr[:, 0], arr[:, 1]
    c = confusion(pred, ref)
    assert c.n == len(pairs)
    if len(pairs):
        assert c.accuracy == pytest.approx(np.mean(pred == ref))
    if pred.any():
        assert c.precision == pytest.approx(np.mean(ref[pred]))
    if ref.any():
        assert c.recall == pytest.approx(np.mean(pred[ref]))
    half = len(pairs) // 2
    parts = confusion(pred[:half], ref[:half]) + confusion(pred[half:], ref[half:])
    assert parts == c
