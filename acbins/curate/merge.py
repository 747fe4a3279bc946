"""Which stores ``acbins merge`` may merge, and the plan of the merged store.

Stores merge only when made alike: the same format version, conventions, intrinsics, render
settings (views, grasps, points, camera, backend, seed, split fraction) and array layouts
(codecs, chunks), so that their shard files can be linked side by side. The first difference
is refused, naming the setting. The same object (mesh digest and scale) in two inputs (or
twice in one) is kept once, from the first input in which it is done (else the first in which
it appears), and reported; two different objects under one id are refused. The label
resolutions present in every input are kept (with identical attributes), the others dropped
and reported.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field

from acbins.curate.derive import Pick, _array_names, array_meta
from acbins.curate.errors import CurateError
from acbins.store.errors import StoreError
from acbins.store.reader import Store
from acbins.store.writer import first_difference  # the writer's resume check, not a copy

# Compared in this order, so the error names the setting a user changed first.
COMPARED = ("format_version", "settings", "conventions", "intrinsics")


@dataclass
class MergePlan:
    """The merged store's objects (``picks``, in input order), the label resolutions kept,
    and what was reported: duplicates dropped, label resolutions dropped."""

    picks: list[Pick]
    labels: list[str]
    duplicates: list[str] = field(default_factory=list)
    dropped_labels: list[str] = field(default_factory=list)

    @property
    def notes(self) -> list[str]:
        return [*self.duplicates, *self.dropped_labels]


def check_compatible(stores: Sequence[Store]) -> None:
    """Refuse (:class:`CurateError`) stores that differ in a setting, naming it and both
    values, or in an array's layout."""
    if len(stores) < 2:
        raise CurateError("merge needs at least two stores")
    paths = [s.path.resolve() for s in stores]
    for k, p in enumerate(paths):
        if p in paths[:k]:
            raise CurateError(f"{p}: given twice")
    ref = stores[0].attrs.model_dump(mode="json")
    for st in stores[1:]:
        have = st.attrs.model_dump(mode="json")
        for key in COMPARED:
            d = first_difference(ref[key], have[key], key)
            if d is not None:
                name, a, b = d
                raise CurateError(
                    f"cannot merge {st.path}: its {name} is {b!r}, {stores[0].path} has {a!r} "
                    "(stores merge only when made with the same settings)"
                )
    for name in _array_names(stores[0], []):
        ref_meta = _layout_of(stores[0], name)
        for st in stores[1:]:
            if _layout_of(st, name) != ref_meta:
                raise CurateError(
                    f"cannot merge {st.path}: array {name} is stored differently from "
                    f"{stores[0].path} (codecs, chunks or dtype)"
                )


def _layout_of(store: Store, name: str) -> str:
    try:
        meta = array_meta(store.path, name)
    except StoreError:
        return "missing"
    meta.pop("shape", None)
    meta.pop("attributes", None)
    return json.dumps(meta, sort_keys=True)


def plan_merge(stores: Sequence[Store]) -> MergePlan:
    """The merged store's objects and label resolutions (see the module docstring)."""
    check_compatible(stores)
    common = set(stores[0].label_specs())
    for st in stores[1:]:
        common &= set(st.label_specs())
    labels = sorted(common)
    for name in labels:
        ref_layout = _layout_of(stores[0], f"labels/{name}")
        for st in stores[1:]:
            if _layout_of(st, f"labels/{name}") != ref_layout:
                raise CurateError(
                    f"cannot merge {st.path}: array labels/{name} is stored differently from "
                    f"{stores[0].path} (codecs, chunks or dtype)"
                )
        ref = stores[0].label_spec(name).model_dump()
        for st in stores[1:]:
            d = first_difference(ref, st.label_spec(name).model_dump(), f"labels/{name}")
            if d is not None:
                raise CurateError(
                    f"cannot merge {st.path}: {d[0]} is {d[2]!r}, {stores[0].path} has "
                    f"{d[1]!r}"
                )
    dropped = []
    for name in sorted({n for s in stores for n in s.label_specs()} - common):
        where = ", ".join(str(s.path) for s in stores if name in s.label_specs())
        dropped.append(f"labels {name} dropped: not in every input (only in {where})")

    # the first done copy of each (mesh, scale), else its first copy
    dones = [st.done for st in stores]  # read once: Store.done re-reads the records
    copies: dict[tuple[str, float], list[Pick]] = {}
    seen_ids: dict[str, tuple[str, float, int]] = {}
    for k, st in enumerate(stores):
        t = st.objects
        for i in range(len(t)):
            key = (str(t.mesh_sha256[i]), float(t.scale[i]))
            oid = str(t.id[i])
            prev = seen_ids.setdefault(oid, (*key, k))
            if prev[:2] != key:
                raise CurateError(
                    f"cannot merge {st.path}: object id {oid!r} names a different object "
                    f"(mesh or scale) in {stores[prev[2]].path}"
                )
            copies.setdefault(key, []).append(Pick(k, i))
    picks, duplicates = [], []
    for key, cands in copies.items():  # dicts keep insertion order: input order
        pk = next((c for c in cands if dones[c.parent][c.index]), cands[0])
        picks.append(pk)
        for c in cands:
            if c != pk:
                duplicates.append(
                    f"duplicate {stores[c.parent].objects.id[c.index]} (mesh {key[0][:12]}..., "
                    f"scale {key[1]:g}) in {stores[c.parent].path} dropped; kept the copy "
                    f"from {stores[pk.parent].path}"
                )
    picks.sort(key=lambda p: (p.parent, p.index))
    return MergePlan(picks, labels, duplicates, dropped)
