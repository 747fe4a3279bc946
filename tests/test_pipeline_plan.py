import random
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pipeline_helpers import make_source

from acbins.errors import SourceError
from acbins.pipeline.plan import (
    assign_splits,
    inspect_object,
    make_plan,
    object_seed,
    plan_source,
    scale_from_id,
)
from acbins.seeds import derive_seed
from acbins.sources.folder import sha256_file


@pytest.fixture
def source(tmp_path: Path) -> Path:
    return make_source(tmp_path / "src", ("Box", "Ball", "Can", "Box"), n_grasps=10)


def test_plan_lists_hashes_and_seeds_every_object(source):
    plan = plan_source(source, root_seed=7, split_test=0.5)
    files = sorted((source / "grasps").glob("*.h5"))
    assert [Path(o.grasp_path).name for o in plan.objects] == [f.name for f in files]
    assert [o.index for o in plan.objects] == [0, 1, 2, 3]
    for o, f in zip(plan.objects, files, strict=True):
        assert o.ok and o.n_grasps == 10 and o.scale == 0.01
        assert o.grasp_sha256 == sha256_file(f)
        assert o.mesh_sha256 == sha256_file(o.mesh_path)
        assert o.seed == derive_seed(7, o.id) == object_seed(7, o.id)
    assert sum(o.split == "test" for o in plan.objects) == 2
    info = plan.source_info()
    assert info.n_files == 4 and info.content_sha256 == plan.content_sha256()


def test_plan_does_not_depend_on_inspection_order(source):
    paths = [str(p) for p in sorted((source / "grasps").glob("*.h5"))]
    inputs = [inspect_object(p) for p in paths]
    a = make_plan(source, inputs, 3, 0.25)
    random.Random(1).shuffle(inputs)
    b = make_plan(source, inputs, 3, 0.25)
    assert a == b


def test_content_hash_follows_the_inputs(source):
    before = plan_source(source).content_sha256()
    mesh = next((source / "meshes").rglob("*.obj"))
    mesh.write_text(mesh.read_text() + "\n# edited\n")
    assert plan_source(source).content_sha256() != before


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.text("abcdef_0123", min_size=1, max_size=8), min_size=0, max_size=40, unique=True),
    st.floats(0.0, 1.0),
    st.integers(0, 2**31),
)
def test_split_count_is_exact_and_order_free(ids, frac, seed):
    splits = assign_splits(ids, seed, frac)
    n_test = sum(s == "test" for s in splits)
    assert n_test == int(frac * len(ids) + 0.5)
    shuffled = list(reversed(ids))
    again = dict(zip(shuffled, assign_splits(shuffled, seed, frac), strict=True))
    assert again == dict(zip(ids, splits, strict=True))


def test_split_depends_on_the_seed():
    ids = [f"Obj_{k:04d}" for k in range(200)]
    a = {i for i, s in zip(ids, assign_splits(ids, 0, 0.1), strict=True) if s == "test"}
    b = {i for i, s in zip(ids, assign_splits(ids, 1, 0.1), strict=True) if s == "test"}
    assert len(a) == len(b) == 20 and a != b
    with pytest.raises(ValueError, match="split_test"):
        assign_splits(ids, 0, 1.5)


def test_unreadable_grasp_file_is_planned_as_a_plan_failure(source):
    bad = source / "grasps" / "Mug_deadbeef_0.25.h5"
    bad.write_bytes(b"not hdf5 at all")
    plan = plan_source(source)
    (o,) = plan.failed
    assert o.id == "Mug_deadbeef_0.25" and o.category == "Mug" and o.scale == 0.25
    assert o.mesh_sha256 == "" and o.grasp_sha256 == sha256_file(bad)
    assert "not an HDF5 file" in o.error and str(bad) in o.error
    assert len(plan) == 5 and sum(x.ok for x in plan.objects) == 4


def test_missing_mesh_is_a_plan_failure(source):
    mesh = next((source / "meshes").rglob("*.obj"))
    mesh.unlink()
    plan = plan_source(source)
    assert len(plan.failed) >= 1
    assert all("mesh file does not exist" in o.error and o.grasp_path in o.error
               for o in plan.failed)


def test_unusable_source_raises(tmp_path):
    with pytest.raises(SourceError, match="does not exist"):
        plan_source(tmp_path / "nowhere")


def test_scale_from_id():
    assert scale_from_id("Mug_abc_0.000268") == 0.000268
    assert scale_from_id("Mug") == 1.0
    assert scale_from_id("Mug_abc_x") == 1.0
    assert scale_from_id("Mug_abc_-2") == 1.0
