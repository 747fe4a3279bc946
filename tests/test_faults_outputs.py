"""Fault injection, outputs: a command that writes never deletes or overwrites a user's files.

Each test sets up the hostile case a user can reach (an output that holds the input, a folder
that merely looks like a store, a run folder that is not a run, aliases of one store), runs the
real command, and checks the exit code, the one-line message, and that every file the user had
is still there, byte for byte (:func:`faults_helpers.tree`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import trimesh
from faults_helpers import one_line, read_only, run_main, tree
from pipeline_helpers import make_source
from store_factory import make_store

import acbins.store as S
from acbins.model.run_guard import check_run_folder, is_run_folder
from acbins.outputs import OutputError, overlap, refuse_foreign_folder, refuse_overlap
from acbins.store.errors import StoreLocked
from acbins.store.lock import StoreLock, lock_path

RENDER = ["--views", "2", "--grasps", "8", "--points", "16", "--width", "32", "--height", "32",
          "--no-progress"]


def _meshes(root: Path) -> Path:
    (root / "Cube").mkdir(parents=True)
    trimesh.creation.box([0.05, 0.05, 0.05]).export(root / "Cube" / "cube.obj")
    return root


# --- the rule itself -----------------------------------------------------------------------------
def test_overlap_names_how_two_paths_meet_also_through_a_symlink(tmp_path):
    (tmp_path / "a" / "b").mkdir(parents=True)
    os.symlink(tmp_path / "a", tmp_path / "alias")
    assert overlap(tmp_path / "a", tmp_path / "a") == "is"
    assert overlap(tmp_path / "a", tmp_path / "a" / "b") == "contains"
    assert overlap(tmp_path / "a" / "b", tmp_path / "a") == "is inside"
    assert overlap(tmp_path / "alias" / "b", tmp_path / "a") == "is inside"
    assert overlap(tmp_path / "a", tmp_path / "ab") is None  # a prefix is not a parent
    with pytest.raises(OutputError, match="the store is inside the input"):
        refuse_overlap(tmp_path / "alias" / "b" / "s.zarr", [None, tmp_path / "a"], what="store")


def test_a_foreign_folder_is_refused_an_empty_or_own_one_is_not(tmp_path):
    refuse_foreign_folder(tmp_path / "new", is_ours=lambda p: False, what="acbins run folder")
    (tmp_path / "empty").mkdir()
    refuse_foreign_folder(tmp_path / "empty", is_ours=lambda p: False, what="acbins run folder")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="not empty and not an acbins run folder"):
        refuse_foreign_folder(tmp_path / "mine", is_ours=lambda p: False, what="acbins run folder")
    refuse_foreign_folder(tmp_path / "mine", is_ours=lambda p: True, what="acbins run folder")


# --- synth ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("meshes_at", ["DIR/meshes", "DIR", "DIR/meshes/Cube", "alias"])
def test_synth_never_deletes_the_meshes_it_was_given(tmp_path, capsys, meshes_at):
    out = tmp_path / "DIR"
    if meshes_at == "alias":  # DIR/meshes is a symlink to the user's mesh folder
        meshes = _meshes(tmp_path / "user_meshes")
        out.mkdir()
        os.symlink(meshes, out / "meshes")
    elif meshes_at == "DIR":
        meshes = _meshes(out)
    else:
        meshes = _meshes(out / "meshes")
        if meshes_at == "DIR/meshes/Cube":
            meshes = meshes / "Cube"
    before = tree(tmp_path)
    code, text = run_main(capsys, "synth", out, "--meshes", meshes, "--overwrite", "--grasps", "8")
    assert code == 2, text
    assert "the synth output" in text and "the input" in text and one_line(text)
    assert tree(tmp_path) == before  # nothing deleted, nothing written


def test_synth_beside_the_users_meshes_still_works(tmp_path, capsys):
    meshes = _meshes(tmp_path / "mine")
    code, text = run_main(capsys, "synth", tmp_path / "out", "--meshes", meshes, "--grasps", "8")
    assert code == 0, text
    assert len(list((tmp_path / "out" / "grasps").glob("*.h5"))) == 1
    assert (meshes / "Cube" / "cube.obj").is_file()


# --- render and the store ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    return make_source(tmp_path_factory.mktemp("src") / "src", categories=("Box",), n_grasps=10)


@pytest.mark.parametrize("junk", ["stray zarr.json", "bare zarr group", "no zarr.json"])
@pytest.mark.parametrize("overwrite", [True, False])
def test_render_never_deletes_a_folder_that_is_not_an_acbins_store(
    source, tmp_path, capsys, junk, overwrite
):
    out = tmp_path / "D"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    if junk == "stray zarr.json":
        (out / "zarr.json").write_text("not even json")
    elif junk == "bare zarr group":
        (out / "zarr.json").write_text(json.dumps({"zarr_format": 3, "node_type": "group"}))
    before = tree(tmp_path)
    args = ["render", source, "--out", out, *RENDER] + (["--overwrite"] if overwrite else [])
    code, text = run_main(capsys, *args)
    assert code == 2, text
    assert "is not an acbins store" in text and "refusing to touch it" in text and one_line(text)
    assert tree(tmp_path) == before


def test_overwrite_removes_only_the_stores_own_entries(tmp_path):
    fs = make_store(tmp_path / "s.zarr", n_objects=2)
    (fs.path / "my_notes.txt").write_text("keep me")
    before = tree(tmp_path)
    objects = fs.objects
    with pytest.raises(S.StoreError, match=r"also holds my_notes\.txt: move them out first"):
        S.create_store(fs.path, settings={"views": 4, "grasps": 20, "points": 64},
                       objects=objects, overwrite=True)
    assert tree(tmp_path) == before
    (fs.path / "my_notes.txt").unlink()
    st = S.create_store(fs.path, settings={"views": 3, "grasps": 20, "points": 64},
                        objects=objects, overwrite=True)
    assert st.n_views == 3 and S.done_indices(fs.path) == []  # replaced, same folder


def test_overwrite_through_a_symlinked_store_replaces_it_in_place(tmp_path):
    fs = make_store(tmp_path / "real.zarr", n_objects=2)
    os.symlink(fs.path, tmp_path / "alias.zarr")
    S.create_store(tmp_path / "alias.zarr", settings={"views": 3, "grasps": 20, "points": 64},
                   objects=fs.objects, overwrite=True)
    assert (tmp_path / "alias.zarr").is_symlink()
    assert S.open_store(tmp_path / "real.zarr").n_views == 3


@pytest.mark.parametrize("where", ["inside", "is", "contains"])
def test_a_store_overlapping_the_source_is_refused_before_anything(source, tmp_path, capsys, where):
    out = {"inside": source / "s.zarr", "is": source, "contains": source.parent}[where]
    before = tree(source)
    code, text = run_main(capsys, "render", source, "--out", out, *RENDER, "--overwrite")
    assert code == 2, text
    assert f"the store {where if where != 'inside' else 'is inside'} the input" in text
    assert tree(source) == before


# --- train ---------------------------------------------------------------------------------------
def test_train_refuses_a_folder_that_is_not_a_run(tmp_path, capsys):
    fs = make_store(tmp_path / "s.zarr", n_objects=2)
    p = tmp_path / "P"
    p.mkdir()
    (p / "config.json").write_text('{"my": "settings"}')
    (p / "metrics.jsonl").write_text('{"my": 1}\n')
    before = tree(p)
    code, text = run_main(capsys, "train", fs.path, "--out", p, "--epochs", "1")
    assert code == 2, text
    assert "not empty and not an acbins run folder" in text and one_line(text)
    assert tree(p) == before


def test_a_run_folder_is_recognised_and_may_not_overlap_the_store(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"train": {"epochs": 1}, "model": {}}))
    assert is_run_folder(run)
    check_run_folder(run, tmp_path / "s.zarr")  # a run stopped before its first checkpoint
    (tmp_path / "ckpt").mkdir()
    (tmp_path / "ckpt" / "last.pt").write_bytes(b"x")
    assert is_run_folder(tmp_path / "ckpt")
    with pytest.raises(OutputError, match="run folder is inside the input"):
        check_run_folder(tmp_path / "s.zarr" / "run", tmp_path / "s.zarr")


# --- show ----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def shown(tmp_path_factory):
    return make_store(tmp_path_factory.mktemp("show") / "s.zarr", n_objects=2, n_points=32)


def test_show_into_a_folder_is_refused_and_a_bare_name_gets_png(shown, tmp_path, capsys):
    d = tmp_path / "pictures"
    d.mkdir()
    code, text = run_main(capsys, "show", shown.path, "--object", "0", "--out", d)
    assert code == 2 and "is a folder; give the picture's file name" in text, text
    code, text = run_main(capsys, "show", shown.path, "--object", "0", "--out", d / "view")
    assert code == 0, text
    assert (d / "view.png").is_file() and text.endswith(f"wrote {d / 'view.png'}")


def test_show_into_the_store_or_a_read_only_folder_is_one_sentence(shown, tmp_path, capsys):
    before = tree(shown.path)
    code, text = run_main(capsys, "show", shown.path, "--object", "0", "--out",
                          shown.path / "v.png")
    assert code == 2 and "the picture is inside the input" in text, text
    assert tree(shown.path) == before
    ro = tmp_path / "ro"
    ro.mkdir()
    with read_only(ro):
        code, text = run_main(capsys, "show", shown.path, "--object", "0", "--out", ro / "v.png")
    assert code == 2 and "cannot write the picture" in text and one_line(text), text
    assert not (ro / "v.png").exists()


# --- one store, two names ------------------------------------------------------------------------
def test_the_lock_is_taken_on_the_resolved_path(tmp_path):
    real = tmp_path / "real.zarr"
    real.mkdir()
    os.symlink(real, tmp_path / "alias.zarr")
    os.symlink(tmp_path, tmp_path / "dir_alias")
    assert lock_path(tmp_path / "alias.zarr") == lock_path(real)
    with StoreLock(real):
        for alias in (tmp_path / "alias.zarr", tmp_path / "dir_alias" / "real.zarr"):
            with pytest.raises(StoreLocked):
                StoreLock(alias).acquire()
    assert not lock_path(real).exists()


def test_synth_overwrite_never_deletes_files_synth_did_not_write(tmp_path, capsys):
    out = tmp_path / "acronym"  # e.g. a real Acronym download, or a user's own grasps
    (out / "grasps").mkdir(parents=True)
    (out / "grasps" / "Mug_10f6e09036350e92b3f21f1b5ad3ab1f_0.0002.h5").write_bytes(b"theirs")
    (out / "meshes" / "Mug").mkdir(parents=True)
    (out / "meshes" / "Mug" / "10f6e09036350e92b3f21f1b5ad3ab1f.obj").write_text("v 0 0 0\n")
    before = tree(tmp_path)
    code, text = run_main(capsys, "synth", out, "--objects", "1", "--grasps", "8", "--overwrite")
    assert code == 2 and "overwrite replaces only what acbins synth wrote" in text, text
    assert tree(tmp_path) == before
    mine = tmp_path / "mine"  # what synth wrote (a category with an underscore too) it replaces
    meshes = _meshes(tmp_path / "user")
    (meshes / "Cube").rename(meshes / "coffee_mug")
    assert run_main(capsys, "synth", mine, "--meshes", meshes, "--grasps", "8")[0] == 0
    code, text = run_main(capsys, "synth", mine, "--objects", "1", "--grasps", "8", "--overwrite")
    assert code == 0, text
    assert [p.name.split("_")[0] for p in (mine / "grasps").glob("*.h5")] == ["Mug"]
