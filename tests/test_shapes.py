"""Built-in objects: watertight, household-sized, graspable somewhere, deterministic."""

from __future__ import annotations

import numpy as np
import pytest

from acbins.conventions import MAX_OPENING
from acbins.grasps.antipodal import antipodal_grasps
from acbins.grasps.oracle import GraspOracle, Reason
from acbins.synth import shapes
from acbins.synth.shapes import CATEGORIES, builtin_object, builtin_objects, category_of


@pytest.mark.parametrize("seed", [0, 7])
@pytest.mark.parametrize("index", range(len(CATEGORIES)))
def test_every_category_is_a_closed_household_solid(index, seed):
    obj = builtin_object(index, seed)
    mesh = obj.mesh
    assert obj.category == CATEGORIES[index]
    assert mesh.is_watertight, obj.category
    assert mesh.is_winding_consistent, obj.category
    assert mesh.volume > 1e-6, obj.category  # > 1 cm^3, and outward normals
    assert mesh.body_count == 1, obj.category
    assert 12 <= len(mesh.faces) <= 4000, obj.category
    np.testing.assert_allclose(mesh.bounds.mean(axis=0), 0.0, atol=1e-9)
    assert 0.02 < mesh.extents.max() < 0.3, (obj.category, mesh.extents)
    assert mesh.extents.min() > 0.01, (obj.category, mesh.extents)


def _graspable_fraction(obj) -> float:
    """Oracle success of 50 collision-screened antipodal grasps on the object."""
    oracle = GraspOracle(obj.mesh)
    poses, contacts = antipodal_grasps(
        obj.mesh, 50, np.random.default_rng(0), rolls=8,
        screen=lambda P: oracle.evaluate(P).reason != Reason.COLLISION,
    )
    assert len(poses) == 50, obj.category
    assert (np.linalg.norm(contacts[:, 1] - contacts[:, 0], axis=1) < MAX_OPENING).all()
    return float(oracle.label(poses).mean())


@pytest.mark.parametrize("index", range(len(CATEGORIES)))
def test_every_category_is_graspable_somewhere(index):
    obj = builtin_object(index, 3)
    assert _graspable_fraction(obj) > 0.5, obj.category


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(CATEGORIES)))
def test_every_category_is_graspable_over_many_seeds(index):
    for seed in range(20):
        obj = builtin_object(index, seed)
        assert _graspable_fraction(obj) > 0.5, (obj.category, seed, obj.params)


def test_same_seed_same_mesh_and_seeds_differ():
    for index in (0, 6, 13):  # a boolean, a hand-built tube and a displaced sphere
        a, b = builtin_object(index, 5), builtin_object(index, 5)
        np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
        np.testing.assert_array_equal(a.mesh.faces, b.mesh.faces)
        assert a.params == b.params
        c = builtin_object(index, 6)
        assert a.params != c.params


def test_fifty_objects_cover_at_least_ten_categories():
    categories = [category_of(i) for i in range(50)]
    assert len(set(categories)) >= 10
    assert categories[: len(CATEGORIES)] == list(CATEGORIES)
    assert [o.category for o in builtin_objects(3, 0)] == list(CATEGORIES[:3])


def test_category_names_fit_acronym_file_names():
    for name in CATEGORIES:
        assert name.isalnum() and name[0].isupper(), name


def test_params_are_floats_in_metres():
    obj = builtin_object(0, 0)  # a mug
    assert all(isinstance(v, float) for v in obj.params.values())
    assert 0.035 <= obj.params["radius"] <= 0.045
    # the handle sticks out beyond the body's radius
    assert obj.mesh.extents[0] > 2 * obj.params["radius"] + 0.01


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="unknown built-in category"):
        shapes.make_shape("Teapot", np.random.default_rng(0))
    with pytest.raises(ValueError, match="seed"):
        builtin_object(0, -1)
    with pytest.raises(ValueError, match="index"):
        category_of(-1)
