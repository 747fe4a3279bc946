"""A store rendered and labelled with a fixed seed is array-equal to the one recorded in
tests/data/golden_render.json (made at commit 99cbb87, before the architecture refactor): moving
code must not move a single float."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import zarr
from pipeline_helpers import make_source

from acbins.pipeline.label import run_label
from acbins.pipeline.render import run_render

GOLDEN = Path(__file__).parent / "data" / "golden_render.json"
SETTINGS = dict(views=4, grasps=20, points=256, seed=7)


def array_digests(store: Path) -> dict[str, str]:
    """sha256 of every array's decoded values (strings joined by newlines), by path."""
    out: dict[str, str] = {}

    def walk(group: zarr.Group, prefix: str) -> None:
        for name, arr in group.arrays():
            a = arr[...]
            if a.dtype.kind in "UTO":
                data = "\n".join(map(str, a.tolist())).encode()
            else:
                data = np.ascontiguousarray(a).tobytes()
            out[prefix + name] = hashlib.sha256(data).hexdigest()
        for name, sub in group.groups():
            walk(sub, prefix + name + "/")

    walk(zarr.open_group(str(store), mode="r"), "")
    return out


def test_same_seed_gives_the_recorded_arrays(tmp_path, client):
    src = make_source(tmp_path / "src", n_grasps=40)
    out = tmp_path / "store.zarr"
    assert run_render(src, out, SETTINGS, client=client).done == 3
    run_label(out, 8, 4)
    golden = json.loads(GOLDEN.read_text())
    got = array_digests(out)
    changed = {k for k in golden if got.get(k) != golden[k]}
    assert not changed, f"arrays differ from the recorded store: {sorted(changed)}"
