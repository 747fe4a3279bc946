"""Built-in household-like objects, generated deterministically from a seed.

Every mesh is in metres, watertight, with outward normals and its axis-aligned bounding box
centred on the origin; "up" is +z (mugs and bottles stand on their base). Sizes are drawn at
household scale, and every shape has a part narrower than the Panda's 0.08 m opening.

Object ``index`` of seed ``seed`` has category ``CATEGORIES[index % len(CATEGORIES)]`` (so any
run of ``len(CATEGORIES)`` consecutive objects holds every category) and its parameters come
from ``acbins.seeds.rng_for(Stream.SYNTH_SHAPE, seed, index)``: building one object never
needs the others.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import trimesh
import trimesh.creation as creation

from acbins.seeds import Stream, rng_for

# CamelCase without underscores: Acronym file names are "<Category>_<hash>_<scale>.h5".
CATEGORIES: tuple[str, ...] = (
    "Mug",
    "Bottle",
    "Box",
    "Can",
    "Ball",
    "Bowl",
    "Banana",
    "Capsule",
    "Cone",
    "Donut",
    "LBlock",
    "TBlock",
    "Rock",
    "Blob",
)

_SECTIONS = 48  # around the axis of revolved shapes: smooth enough, a few thousand faces at most


@dataclass(frozen=True)
class BuiltinObject:
    """One built-in object: its category, mesh (metres, bbox centred on the origin) and the
    parameters it was drawn with (metres)."""

    index: int
    seed: int
    category: str
    mesh: trimesh.Trimesh
    params: dict[str, float] = field(default_factory=dict)


def category_of(index: int) -> str:
    """The category of built-in object ``index`` (cycles through :data:`CATEGORIES`)."""
    if index < 0:
        raise ValueError(f"object index must be >= 0, got {index}")
    return CATEGORIES[index % len(CATEGORIES)]


def builtin_object(index: int, seed: int) -> BuiltinObject:
    """Built-in object ``index`` of ``seed``: the same arguments give the same mesh, bit for bit."""
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    category = category_of(index)
    rng = rng_for(Stream.SYNTH_SHAPE, seed, index)
    mesh, params = make_shape(category, rng)
    return BuiltinObject(index=index, seed=seed, category=category, mesh=mesh, params=params)


def builtin_objects(n: int, seed: int) -> list[BuiltinObject]:
    """The first ``n`` built-in objects of ``seed``."""
    return [builtin_object(i, seed) for i in range(n)]


def make_shape(category: str, rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    """A mesh of ``category`` (metres, bbox centred on the origin) with parameters drawn from
    ``rng``, and those parameters."""
    try:
        maker = _MAKERS[category]
    except KeyError:
        raise ValueError(f"unknown built-in category {category!r}; known: {CATEGORIES}") from None
    mesh, params = maker(rng)
    return _finish(mesh), {k: float(v) for k, v in params.items()}


# --- makers: each draws its parameters from rng, returns (mesh, params) ---------------------------


def _box(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    # one side fits the gripper; the other two are free (cereal box, book, soap bar ...)
    dims = np.array([rng.uniform(0.02, 0.07), rng.uniform(0.04, 0.16), rng.uniform(0.05, 0.22)])
    dims = dims[rng.permutation(3)]
    return creation.box(extents=dims), {"x": dims[0], "y": dims[1], "z": dims[2]}


def _can(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    r, h = rng.uniform(0.02, 0.038), rng.uniform(0.05, 0.2)
    return creation.cylinder(radius=r, height=h, sections=_SECTIONS), {"radius": r, "height": h}


def _ball(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    r = rng.uniform(0.02, 0.037)
    return creation.icosphere(subdivisions=3, radius=r), {"radius": r}


def _capsule(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    r, h = rng.uniform(0.012, 0.035), rng.uniform(0.03, 0.15)
    # lying on its side, like a pill box or a rolling pin
    mesh = creation.capsule(height=h, radius=r, count=[24, 12])
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0.0, 1.0, 0.0]))
    return mesh, {"radius": r, "height": h}


def _cone(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    # the base may be wider than the gripper; the part near the apex is not. Slender enough
    # (r <= 0.4 h, sides within 22 degrees of the axis) that jaws across it are antipodal.
    h = rng.uniform(0.08, 0.16)
    r = rng.uniform(0.025, min(0.05, 0.4 * h))
    return creation.cone(radius=r, height=h, sections=_SECTIONS), {"radius": r, "height": h}


def _donut(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    major, minor = rng.uniform(0.03, 0.06), rng.uniform(0.01, 0.02)
    mesh = creation.torus(major, minor, major_sections=48, minor_sections=16)
    return mesh, {"major_radius": major, "minor_radius": minor}


def _bowl(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    radius, height = rng.uniform(0.06, 0.1), rng.uniform(0.04, 0.08)
    wall = rng.uniform(0.004, 0.008)
    base = rng.uniform(0.35, 0.55) * radius
    theta = np.linspace(0.0, np.pi / 2, 10)
    outer = np.c_[base + (radius - base) * np.sin(theta), height * (1.0 - np.cos(theta))]
    # the inner surface is the outer one moved in by the wall thickness, rim at the same height
    inner = np.c_[outer[:, 0] - wall, np.minimum(outer[:, 1] + wall, height)][::-1]
    profile = np.vstack([[0.0, 0.0], outer, inner, [0.0, wall]])
    mesh = _revolve(profile)
    return mesh, {"radius": radius, "height": height, "wall": wall, "base": base}


def _mug(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    radius, height = rng.uniform(0.035, 0.045), rng.uniform(0.08, 0.11)
    wall, bottom = rng.uniform(0.004, 0.006), rng.uniform(0.006, 0.01)
    handle_r = rng.uniform(0.022, 0.032) * height / 0.1
    handle_t = rng.uniform(0.005, 0.008)
    body = _revolve(np.array([[0.0, 0.0], [radius, 0.0], [radius, height], [0.0, height]]))
    # a torus standing in the xz-plane, half buried in the wall; the cavity cut below removes
    # whatever of it would poke into the inside
    handle = creation.torus(handle_r, handle_t, major_sections=32, minor_sections=12)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1.0, 0.0, 0.0]))
    handle.apply_translation([radius + 0.35 * handle_r, 0.0, height / 2])
    cavity = creation.cylinder(
        radius=radius - wall, height=height, sections=_SECTIONS,
        transform=trimesh.transformations.translation_matrix([0.0, 0.0, bottom + height / 2]),
    )
    solid = trimesh.boolean.union([body, handle], engine="manifold")
    mesh = trimesh.boolean.difference([solid, cavity], engine="manifold")
    params = {"radius": radius, "height": height, "wall": wall, "bottom": bottom,
              "handle_radius": handle_r, "handle_thickness": handle_t}
    return mesh, params


def _bottle(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    body_r, body_h = rng.uniform(0.025, 0.04), rng.uniform(0.1, 0.18)
    neck_r, neck_h = rng.uniform(0.01, 0.016), rng.uniform(0.02, 0.05)
    shoulder_h = rng.uniform(0.02, 0.05)
    s = np.linspace(0.0, 1.0, 8)
    shoulder = np.c_[neck_r + (body_r - neck_r) * 0.5 * (1 + np.cos(np.pi * s)),
                     body_h + shoulder_h * s]
    top = body_h + shoulder_h + neck_h
    profile = np.vstack([[0.0, 0.0], [body_r, 0.0], shoulder, [neck_r, top], [0.0, top]])
    mesh = _revolve(profile)
    params = {"body_radius": body_r, "body_height": body_h, "neck_radius": neck_r,
              "neck_height": neck_h, "shoulder_height": shoulder_h}
    return mesh, params


def _banana(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    bend, span = rng.uniform(0.08, 0.15), rng.uniform(0.9, 1.5)
    thickness = rng.uniform(0.013, 0.02)
    theta = np.linspace(-span / 2, span / 2, 28)
    path = np.c_[bend * np.sin(theta), np.zeros_like(theta), -bend * np.cos(theta)]
    s = np.linspace(0.0, 1.0, len(theta))
    radii = thickness * (0.3 + 0.7 * np.sin(np.pi * s) ** 0.6)  # tapers to both ends
    mesh = _tube(path, radii, np.array([0.0, 1.0, 0.0]), sections=16, squash=0.85)
    return mesh, {"bend_radius": bend, "span": span, "thickness": thickness}


def _l_block(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    w, d = rng.uniform(0.02, 0.045), rng.uniform(0.02, 0.06)
    foot, leg = rng.uniform(0.06, 0.15), rng.uniform(0.06, 0.15)
    horizontal = creation.box(extents=[foot, d, w])
    horizontal.apply_translation([foot / 2, 0.0, w / 2])
    vertical = creation.box(extents=[w, d, leg])
    vertical.apply_translation([w / 2, 0.0, leg / 2])
    mesh = trimesh.boolean.union([horizontal, vertical], engine="manifold")
    return mesh, {"thickness": w, "depth": d, "foot": foot, "leg": leg}


def _t_block(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    w, d = rng.uniform(0.02, 0.045), rng.uniform(0.02, 0.06)
    bar, stem = rng.uniform(0.08, 0.16), rng.uniform(0.05, 0.14)
    top = creation.box(extents=[bar, d, w])
    top.apply_translation([0.0, 0.0, stem + w / 2])
    upright = creation.box(extents=[w, d, stem + w / 2])
    upright.apply_translation([0.0, 0.0, (stem + w / 2) / 2])
    mesh = trimesh.boolean.union([top, upright], engine="manifold")
    return mesh, {"thickness": w, "depth": d, "bar": bar, "stem": stem}


def _semi_axes(rng: np.random.Generator) -> np.ndarray:
    # one axis within the gripper's reach, the others up to household size
    axes = np.array([rng.uniform(0.012, 0.032), rng.uniform(0.02, 0.06), rng.uniform(0.025, 0.08)])
    return axes[rng.permutation(3)]


def _rock(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    axes = _semi_axes(rng)
    n = int(rng.integers(16, 40))
    directions = _unit(rng.standard_normal((n, 3)))
    points = directions * rng.uniform(0.75, 1.0, (n, 1)) * axes
    mesh = trimesh.convex.convex_hull(points)
    return mesh, {"a": axes[0], "b": axes[1], "c": axes[2], "points": n}


def _blob(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict]:
    axes = _semi_axes(rng)
    sphere = creation.icosphere(subdivisions=3, radius=1.0)
    u = _unit(sphere.vertices)
    # a radius that varies smoothly with direction stays star-shaped, so the surface never
    # crosses itself; the amplitudes keep the radius within [0.52, 1.48]
    k = 4
    dirs = _unit(rng.standard_normal((k, 3)))
    freq, phase = rng.uniform(1.5, 4.0, k), rng.uniform(0.0, 2 * np.pi, k)
    amp = rng.uniform(0.03, 0.12, k)
    radius = 1.0 + (amp * np.sin(freq * (u @ dirs.T) + phase)).sum(axis=1)
    mesh = trimesh.Trimesh(u * radius[:, None] * axes, sphere.faces, process=False)
    return mesh, {"a": axes[0], "b": axes[1], "c": axes[2], "bumpiness": amp.sum()}


_MAKERS: dict[str, Callable[[np.random.Generator], tuple[trimesh.Trimesh, dict]]] = {
    "Mug": _mug,
    "Bottle": _bottle,
    "Box": _box,
    "Can": _can,
    "Ball": _ball,
    "Bowl": _bowl,
    "Banana": _banana,
    "Capsule": _capsule,
    "Cone": _cone,
    "Donut": _donut,
    "LBlock": _l_block,
    "TBlock": _t_block,
    "Rock": _rock,
    "Blob": _blob,
}
assert set(_MAKERS) == set(CATEGORIES)


# --- helpers ------------------------------------------------------------------------------------


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _revolve(profile: np.ndarray) -> trimesh.Trimesh:
    """Solid of revolution about +z of a closed (r, z) profile that starts and ends on the axis."""
    return creation.revolve(profile, sections=_SECTIONS)


def _tube(
    path: np.ndarray, radii: np.ndarray, binormal: np.ndarray, sections: int, squash: float = 1.0
) -> trimesh.Trimesh:
    """A closed tube of varying radius along a planar ``path (P, 3)`` whose plane has normal
    ``binormal``; each end is closed by a cone to a tip on the path's extension."""
    tangent = np.gradient(path, axis=0)
    tangent = _unit(tangent)
    normal = _unit(np.cross(binormal, tangent))
    phi = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    ring = (np.cos(phi)[None, :, None] * normal[:, None, :]
            + squash * np.sin(phi)[None, :, None] * binormal[None, None, :])
    rings = path[:, None, :] + radii[:, None, None] * ring  # (P, S, 3)
    tips = np.stack(
        [path[0] - 0.6 * radii[0] * tangent[0], path[-1] + 0.6 * radii[-1] * tangent[-1]]
    )
    n_path = len(path)
    vertices = np.vstack([rings.reshape(-1, 3), tips])
    idx = np.arange(n_path * sections).reshape(n_path, sections)
    a, b = idx[:-1], np.roll(idx[:-1], -1, axis=1)
    c, d = np.roll(idx[1:], -1, axis=1), idx[1:]
    side = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)]).reshape(-1, 3)
    first, last = idx[0], idx[-1]
    tip0, tip1 = n_path * sections, n_path * sections + 1
    cap0 = np.stack([np.full(sections, tip0), np.roll(first, -1), first], -1)
    cap1 = np.stack([np.full(sections, tip1), last, np.roll(last, -1)], -1)
    return trimesh.Trimesh(vertices, np.vstack([side, cap0, cap1]), process=False)


def _finish(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Merge, orient outwards and centre the bounding box on the origin; float64 throughout."""
    mesh = trimesh.Trimesh(np.asarray(mesh.vertices, dtype=np.float64), mesh.faces, process=True)
    if mesh.volume < 0:  # profiles of either orientation revolve; the winding follows them
        mesh.invert()
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    return mesh
