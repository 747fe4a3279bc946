"""Convex pieces that keep thin parts: the geometric criterion of acbins.sim.decompose."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from acbins.sim.decompose import convex_pieces, proud_error, tolerance


def small_table(top=(0.06, 0.06, 0.004), leg=0.004, height=0.046) -> trimesh.Trimesh:
    """A toy table (metres): a thin top on four thin legs, one watertight mesh."""
    t = trimesh.transformations.translation_matrix
    parts = [trimesh.creation.box(top, t((0, 0, height - top[2] / 2)))]
    inset = top[0] / 2 - leg / 2
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append(trimesh.creation.box((leg, leg, height - top[2] + 1e-4),
                                              t((sx * inset, sy * inset, (height - top[2]) / 2))))
    mesh = trimesh.boolean.union(parts)
    assert mesh.is_watertight
    return mesh


def test_tolerance_is_absolute_and_relative():
    big = trimesh.creation.box((1.0, 1.0, 1.0))
    tiny = trimesh.creation.box((0.02, 0.02, 0.02))
    assert tolerance(big) == pytest.approx(0.002)  # 2 mm cap
    assert tolerance(tiny) == pytest.approx(0.01 * np.sqrt(3) * 0.02)  # 1 % of the diagonal


def test_proud_error_sees_a_hull_that_bridges_the_legs():
    table = small_table()
    assert proud_error(table, [(table.vertices, table.faces)]) < 1e-3  # the mesh itself
    hull = table.convex_hull  # one piece: the space between the legs filled in
    assert proud_error(table, [(hull.vertices, hull.faces)]) > 0.005


def test_thin_parts_of_a_small_table_are_kept(tmp_path):
    # about 1 s of CoACD on this 76-face mesh
    table = small_table()
    dec = convex_pieces(table, cache_dir=tmp_path)
    assert dec.passes >= 1 and dec.n_pieces >= 5  # the top and four legs at least
    assert dec.criterion_met, (dec.error, dec.tolerance)
    assert dec.volume_ratio < 1.25  # nothing bridged: the pieces hold about the mesh's volume
    # every leg is a piece of about its own size, not merged with the top or a neighbour
    centres = np.array([v.mean(axis=0) for v, _ in dec.pieces])
    for sx in (-1, 1):
        for sy in (-1, 1):
            near = np.linalg.norm(centres[:, :2] - [sx * 0.028, sy * 0.028], axis=1) < 0.006
            assert near.any()
    again = convex_pieces(table, cache_dir=tmp_path)
    assert again.cached and again.error == pytest.approx(dec.error)
