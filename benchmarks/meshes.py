"""Benchmark meshes: one mug (8 cm wide, 10 cm tall, with a handle) at ~2k, ~20k and ~200k faces."""

from __future__ import annotations

import numpy as np
import trimesh

# faces grow with the sections of the body and of the handle torus
_MUG_SECTIONS = {"mug-2k": (96, 28), "mug-20k": (720, 112), "mug-200k": (6000, 400)}


def mug(name: str) -> trimesh.Trimesh:
    """A watertight mug in metres, by name (see ``MESH_NAMES``)."""
    body_sections, handle_sections = _MUG_SECTIONS[name]
    body = trimesh.creation.annulus(r_min=0.036, r_max=0.04, height=0.1, sections=body_sections)
    body.apply_translation([0, 0, 0.05])
    bottom = trimesh.creation.cylinder(radius=0.0365, height=0.008, sections=body_sections)
    bottom.apply_translation([0, 0, 0.004])
    handle = trimesh.creation.torus(
        major_radius=0.028, minor_radius=0.006, major_sections=handle_sections,
        minor_sections=max(8, handle_sections // 2),
    )
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([0.062, 0, 0.05])
    return trimesh.boolean.union([body, bottom, handle], engine="manifold")


MESH_NAMES = tuple(_MUG_SECTIONS)
