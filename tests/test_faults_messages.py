"""Fault injection, messages: each refused input is one clear sentence and exit code 2 (or a
recorded per-object reason that says what to fix), never pydantic's report or a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest
import trimesh
from faults_helpers import one_line, read_only, run_main
from pipeline_helpers import make_source
from store_factory import make_store

from acbins.errors import validation_message
from acbins.pipeline.render import run_render
from acbins.store.schema import RenderSettings
from acbins.synth.build import synth_folder

RENDER = ["--views", "2", "--grasps", "8", "--points", "16", "--width", "32", "--height", "32",
          "--workers", "1", "--no-progress"]


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    return make_source(tmp_path_factory.mktemp("src") / "src", categories=("Box",), n_grasps=10)


@pytest.mark.parametrize(
    "option, says",
    [
        (["--views", "0"], "--views: must be greater than or equal to 1 (got 0)"),
        (["--distance", "0.5", "0.1"], "--distance: distance must satisfy 0 < lo <= hi"),
        (["--yfov", "200"], "--yfov: must be less than 180 (got 200.0)"),
        (["--split-test", "2"], "--split-test: must be less than or equal to 1 (got 2.0)"),
        (["--seed", "-1"], "--seed: must be greater than or equal to 0 (got -1)"),
    ],
)
def test_a_bad_render_option_is_one_sentence_naming_it(source, tmp_path, capsys, option, says):
    code, text = run_main(capsys, "render", source, "--out", tmp_path / "s.zarr", *RENDER,
                          *option)
    assert code == 2 and says in text, text
    assert "pydantic" not in text and "http" not in text and one_line(text)
    assert not (tmp_path / "s.zarr").exists()


def test_validation_message_of_a_library_call_names_the_field():
    with pytest.raises(ValueError) as e:
        RenderSettings(views=0, yfov_deg=0)
    msg = validation_message(e.value)
    assert msg == ("views: must be greater than or equal to 1 (got 0); "
                   "yfov_deg: must be greater than 0 (got 0)")
    assert validation_message(RuntimeError("plain")) == "plain"


def test_a_scale_that_makes_the_object_invisible_says_to_check_the_scale(tmp_path, client):
    src = make_source(tmp_path / "src", categories=("Box",), scale=1e-9)
    s = run_render(src, tmp_path / "s.zarr", {"views": 2, "grasps": 8, "points": 16, "width": 32,
                                               "height": 32}, client=client)
    assert len(s.failed) == 1 and "is the scale right?" in s.failed[0].error, s.failed
    assert "[6e-09, 4e-09, 8e-09] m" in s.failed[0].error  # not rounded to zeros


def test_synth_with_a_wrong_scale_says_so(tmp_path):
    (tmp_path / "m" / "Cube").mkdir(parents=True)
    trimesh.creation.box([50.0, 50.0, 50.0]).export(tmp_path / "m" / "Cube" / "c.obj")  # mm
    rep = synth_folder(tmp_path / "out", meshes=tmp_path / "m", scale=1e-9, grasps=8)
    assert not rep.objects and len(rep.failures) == 1
    assert "is --scale right (0.001 for millimetres" in rep.failures[0].error
    rep = synth_folder(tmp_path / "out2", meshes=tmp_path / "m", scale=0.001, grasps=8)
    assert len(rep.objects) == 1 and not rep.failures


def test_stats_plot_into_a_read_only_folder_is_one_sentence(tmp_path, capsys):
    fs = make_store(tmp_path / "s.zarr", n_objects=2)
    ro = tmp_path / "ro"
    ro.mkdir()
    with read_only(ro):
        code, text = run_main(capsys, "stats", fs.path, "--plot", ro / "p.png")
    assert code == 2 and "cannot write the plot" in text and one_line(text), text
