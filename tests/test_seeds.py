"""One derivation for every seed (acbins.seeds), and each object's render seed in the store."""

from __future__ import annotations

import json
import shutil

import numpy as np
import zarr
from store_factory import make_store

import acbins.store as S
from acbins.seeds import Stream, derive_seed, object_seed, rng_for, seed_for
from acbins.store import layout
from acbins.store.validate import validate


def test_the_derivation_is_fixed():
    # the first 63 bits of sha256("0\x1fMug_1"): a changed scheme would re-render every store
    assert derive_seed(0, "Mug_1") == object_seed(0, "Mug_1") == 4326146998990817196
    assert 0 <= derive_seed(2**40, "x", 3) < 2**63


def test_streams_are_separate_and_repeatable():
    a = seed_for(Stream.EVAL_VIEWS, 0, 5)
    assert a == seed_for(Stream.EVAL_VIEWS, 0, 5) == seed_for("evaluate/views", 0, 5)
    assert a != seed_for(Stream.EVAL_TOPK, 0, 5) and a != seed_for(Stream.EVAL_VIEWS, 1, 5)
    # the render streams keep their names: the keys used before the module existed
    assert seed_for(Stream.CAMERAS, 7) == derive_seed(7, "cameras")
    assert np.array_equal(rng_for(Stream.POINTS, 7).random(3),
                          np.random.default_rng(derive_seed(7, "points")).random(3))  # fmt: skip


def test_the_store_records_each_objects_seed_and_validate_checks_it(tmp_path):
    fs = make_store(tmp_path / "s.zarr", n_objects=3, seed=11)
    store = S.open(fs.path)
    want = [object_seed(11, str(i)) for i in store.objects.id]
    assert store.objects.seed.tolist() == want
    assert validate(fs.path) == []
    z = zarr.open_array(str(fs.path / layout.OBJECT_SEED), mode="r+")
    z[1] = 12345
    defects = validate(fs.path)
    assert any(d.where == layout.OBJECT_SEED and "index 1" in d.what for d in defects)


def test_a_store_made_before_objects_seed_reads_the_derived_seed(tmp_path):
    fs = make_store(tmp_path / "s.zarr", n_objects=2, seed=3)
    shutil.rmtree(fs.path / layout.OBJECT_SEED)
    doc = json.loads((fs.path / "zarr.json").read_text())
    doc["attributes"]["format_version"] = "1.2.0"
    (fs.path / "zarr.json").write_text(json.dumps(doc))
    store = S.open(fs.path)
    assert store.objects.seed.tolist() == [object_seed(3, str(i)) for i in store.objects.id]
    assert validate(fs.path) == []
