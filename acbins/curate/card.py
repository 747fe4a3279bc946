"""The dataset card (``README.md``) of an export: what each field is, its units and frame, where
the data came from and under which licence, and how it was made. Its YAML header names the
splits' files, so Hugging Face ``datasets.load_dataset(DIR, split="test")`` reads the export."""

from __future__ import annotations

import json
from typing import Any

from acbins import conventions
from acbins.store.reader import Store

# ACRONYM's grasps and labels (NVlabs/acronym, examples' ATTRIBUTION): CC BY-NC 4.0; its meshes
# are ShapeNetSem's, under ShapeNet's terms of use.
ACRONYM_LICENCE = (
    "ACRONYM grasps and FleX labels (Eppner, Mousavian, Fox, ICRA 2021): CC BY-NC 4.0. Meshes: "
    "ShapeNetSem, under the ShapeNet terms of use (non-commercial research and education)."
)

FIELDS = (
    ("points", "(n, 3) float32", "the view's valid points, camera frame (OpenCV: x right, y "
     "down, z forward), metres"),
    ("camera_pose", "(4, 4) float32", "the camera's pose in the object frame: p_obj = "
     "camera_pose @ p_cam"),
    ("grasps", "(G, 7) float32", "camera-frame grasps: translation (m), then quaternion w, x, y, "
     "z; grasp frame: origin at the gripper base, +z approach, x closing"),
    ("success", "(G,) bool", "the grasp's success label"),
    ("labels_y{ny}p{np}", "(G, 2) uint8", "[c_pitch, c_yaw]: the bin of the grasp's approach "
     "direction, pitch over [0, pi] in np bins, yaw over [0, 2 pi) in ny bins"),
    ("object_index, object_id, category, split, mesh_sha256, scale, view, n_points", "scalars",
     "which object and view; scale is object/scale (mesh units to metres)"),
)


def _yaml_configs(index: dict[str, Any]) -> str:
    ext = "tar" if index["format"] == "webdataset" else "parquet"
    lines = ["configs:", "- config_name: default", "  data_files:"]
    for split in index["splits"]:
        lines += [f"  - split: {split}", f"    path: {split}/*.{ext}"]
    return "\n".join(lines)


def _licence(store: Store) -> str:
    quality = store.attrs.settings.quality
    if quality == "flex":
        return ACRONYM_LICENCE
    return (
        f"The success labels are acbins' `{quality}` judge's (MIT, as acbins); the meshes and "
        "grasp poses are those of the source folder below, under its own licence (ACRONYM's "
        f"if it is ACRONYM's: {ACRONYM_LICENCE})"
    )


def dataset_card(store: Store, index: dict[str, Any]) -> str:
    """The card of the export described by ``index`` (as written to ``index.json``) of
    ``store``, as Markdown with a YAML header."""
    a = store.attrs
    s = a.settings
    rows = "\n".join(f"| `{n}` | {shape} | {what} |" for n, shape, what in FIELDS)
    splits = "\n".join(
        f"| {sp} | {d['objects']} | {d['views']} | {d['shards']} | `{d['pattern']}` |"
        for sp, d in index["splits"].items()
    )
    src = a.source
    source = (
        f"`{src.path}` ({src.n_files} grasp files, read as {src.kind}, content sha256 "
        f"{src.content_sha256[:16]}...)" if src is not None else "not recorded"
    )
    load = (
        'datasets.load_dataset("DIR", split="test")' if "test" in index["splits"]
        else 'datasets.load_dataset("DIR", split="train")'
    )
    wds = ' or `webdataset.WebDataset("DIR/<files>")`' if index["format"] == "webdataset" else ""
    return f"""---
{_yaml_configs(index)}
---
# acbins export of `{store.path.name}`

One sample per camera view of an approach-constrained grasp dataset, made by acbins
{a.code_version} (`acbins export --format {index["format"]}`) from the store
`{index["store"]}` (format {a.format_version}, sha256 {index["store_sha256"][:16]}...).

## Splits (held out by object)

| split | objects | views | shards | files |
|---|---|---|---|---|
{splits}

Read it with `{load}` (Hugging Face datasets){wds}.

## Fields

| field | shape, dtype | meaning |
|---|---|---|
{rows}

Label resolutions in this export: {", ".join(index["label_specs"]) or "none"}. Pitch is
`arccos(a_z)`, yaw `atan2(a_y, a_x) mod 2 pi` of the approach vector `a` (the camera-frame grasp
rotation's third column); `c_pitch = min(floor(np * pitch / pi), np - 1)`, likewise for yaw
(yaw convention: {conventions.YAW_CONVENTION}).

## How it was made

- Source: {source}; success from its `{s.quality}` quality.
- Render: {s.views} camera views per object ({s.width} x {s.height} px, vertical field of view
  {s.yfov_deg} degrees, distance {s.distance[0]}-{s.distance[1]} m, backend {s.backend}), {s.points}
  points per view by farthest-point sampling, {s.grasps} grasps per object; root seed {s.seed}.
- Views with no points are {"included" if index["include_empty"] else "left out"}.
- The full settings: `index.json` beside this card, and the store's root attributes.

## Licence

{_licence(store)}

<!-- acbins export {json.dumps(index["acbins_export"])} -->
"""
