"""`acbins render --quality NAME`: which grasp quality becomes grasps/success."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import zarr
from pipeline_helpers import make_source
from zarr.storage import LocalStore

from acbins.errors import SourceError
from acbins.pipeline.render import run_render
from acbins.sources.acronym import read_grasp_file, read_quality
from acbins.sources.folder import list_grasp_files
from acbins.store import StoreMismatch

SETTINGS = dict(views=2, grasps=20, points=32, width=48, height=48, backend="raycast", seed=1)


def _add_quality(source, name="mujoco"):
    """Give every grasp file a second quality: the FleX labels inverted (easy to tell apart)."""
    for path in list_grasp_files(source):
        with h5py.File(path, "r+") as f:
            flex = f["grasps/qualities/flex/object_in_gripper"][()]
            f.create_dataset(f"grasps/qualities/{name}/object_in_gripper",
                             data=(1 - flex).astype(np.int8))


def test_read_quality(tmp_path):
    source = make_source(tmp_path / "src", n_grasps=10)
    path = list_grasp_files(source)[0]
    gf = read_grasp_file(path)
    np.testing.assert_array_equal(read_quality(gf, "flex"), gf.success)
    with pytest.raises(SourceError, match="no quality 'mujoco'"):
        read_quality(gf, "mujoco")
    _add_quality(source)
    np.testing.assert_array_equal(read_quality(read_grasp_file(path), "mujoco"), ~gf.success)


@pytest.mark.slow
def test_render_with_another_quality_and_refuse_a_resume_with_flex(tmp_path, client):
    source = make_source(tmp_path / "src", n_grasps=30)
    _add_quality(source)
    out = tmp_path / "s.zarr"
    summary = run_render(source, out, {**SETTINGS, "quality": "mujoco"}, client=client)
    assert summary.exit_code == 0
    store = LocalStore(out, read_only=True)
    success = zarr.open_array(store, path="grasps/success", mode="r")[:]
    index = zarr.open_array(store, path="grasps/source_index", mode="r")[:]
    ids = zarr.open_array(store, path="objects/id", mode="r")[:]
    for o, oid in enumerate(ids):
        gf = read_grasp_file(source / "grasps" / f"{oid}.h5")
        np.testing.assert_array_equal(success[o], ~gf.success[index[o]])
    assert zarr.open_group(store, mode="r").attrs["settings"]["quality"] == "mujoco"
    with pytest.raises(StoreMismatch, match="quality"):
        run_render(source, out, SETTINGS, client=client)
