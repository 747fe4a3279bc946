"""The render's split: a fraction that leaves one split empty is said, never silent."""

from __future__ import annotations

from acbins.pipeline.plan import assign_splits, empty_split_warning


def test_a_fraction_too_small_for_the_objects_warns():
    ids = ["a", "b"]
    splits = assign_splits(ids, 0, 0.1)
    assert splits == ["train", "train"]
    w = empty_split_warning(splits, 0.1)
    assert w is not None and "2 objects puts no object in the test split" in w
    assert "--split-test 0" in w


def test_a_fraction_that_takes_every_object_warns_about_train():
    splits = assign_splits(["a"], 0, 0.9)
    assert splits == ["test"]
    w = empty_split_warning(splits, 0.9)
    assert w is not None and "1 object puts no object in the train split" in w


def test_explicit_all_train_or_all_test_and_real_splits_do_not_warn():
    ids = [f"o{i}" for i in range(30)]
    assert empty_split_warning(assign_splits(ids, 0, 0.0), 0.0) is None
    assert empty_split_warning(assign_splits(ids, 0, 1.0), 1.0) is None
    splits = assign_splits(ids, 0, 0.1)
    assert splits.count("test") == 3 and empty_split_warning(splits, 0.1) is None
    assert empty_split_warning([], 0.1) is None
