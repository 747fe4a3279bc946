"""Fault injection, relabel outputs: `acbins relabel SRC --out DIR` writes only into a new folder
or into its own output of the same source, and one run at a time.

Each test runs the real command on a user's folder it must not touch and checks the exit code,
the one-line message and every file byte for byte (:func:`faults_helpers.tree`)."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from faults_helpers import one_line, run_main, tree
from pipeline_helpers import make_source

from acbins.pipeline.relabel import RelabelRefused, claim_output, run_relabel
from acbins.store.errors import StoreLocked
from acbins.store.lock import StoreLock, lock_path


def _src(tmp_path):
    return make_source(tmp_path / "src", categories=("Box", "Can"), n_grasps=6)


def _users_acronym_folder(src, tmp_path):
    """A user's own Acronym-style folder holding files of the same names as the source's: a
    grasp file with an attribute of theirs, an edited mesh."""
    user = tmp_path / "mine"
    for p in src.rglob("*"):
        if p.is_file():
            (user / p.relative_to(src)).parent.mkdir(parents=True, exist_ok=True)
            (user / p.relative_to(src)).write_bytes(p.read_bytes())
    g = next((user / "grasps").glob("*.h5"))
    with h5py.File(g, "r+") as f:
        f.attrs["my_note"] = "checked by hand"
    m = next((user / "meshes").rglob("*.obj"))
    m.write_text(m.read_text() + "# edited\n")
    return user


def test_relabel_into_a_users_acronym_folder_is_refused_with_or_without_overwrite(
        tmp_path, capsys):
    src = _src(tmp_path)
    user = _users_acronym_folder(src, tmp_path)
    before = tree(tmp_path)
    for extra in ([], ["--overwrite"]):
        code, text = run_main(capsys, "relabel", src, "--out", user, "--judge", "oracle", *extra)
        assert code == 2, text
        assert "is not a relabel output" in text and one_line(text)
        assert tree(tmp_path) == before  # the attribute and the edited mesh kept
    assert not lock_path(user).exists()  # released


def test_relabel_of_an_output_back_into_its_source_is_refused(tmp_path, client, capsys):
    src = _src(tmp_path)
    r2rel = tmp_path / "r2rel"
    s = run_relabel(src, r2rel, judge="oracle", client=client)
    assert s.done == 2 and s.exit_code == 0
    with open(r2rel / ".acbins-relabel" / "settings.json") as f:
        assert json.load(f)["source"] == str(src.resolve())
    other = make_source(tmp_path / "other", categories=("Box", "Can"), n_grasps=6, seed=1)
    before = tree(tmp_path)
    code, text = run_main(capsys, "relabel", r2rel, "--out", src, "--judge", "oracle")
    assert code == 2 and "is not a relabel output" in text and one_line(text), text
    # a relabel output of another source: refused without --overwrite
    code, text = run_main(capsys, "relabel", other, "--out", r2rel, "--judge", "oracle")
    assert code == 2 and f"is the relabel output of {src.resolve()}" in text, text
    assert tree(tmp_path) == before  # every grasp file of src (and of r2rel) as it was
    # the same source again: a resume (nothing to do, no cluster needed)
    again = run_relabel(src, r2rel, judge="oracle")
    assert (again.skipped, again.done) == (2, 0)
    assert tree(tmp_path) == before


def test_overwrite_of_a_relabel_output_removes_only_what_relabel_wrote(tmp_path, client):
    src = _src(tmp_path)
    out = tmp_path / "out"
    run_relabel(src, out, judge="oracle", client=client)
    (out / "notes.txt").write_text("mine")
    other = make_source(tmp_path / "other", categories=("Ball",), n_grasps=6, seed=2)
    s = run_relabel(other, out, judge="oracle", client=client, overwrite=True)
    assert s.done == 1 and (out / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in (out / "grasps").iterdir()) == \
        sorted(p.name for p in (other / "grasps").iterdir())
    with h5py.File(next((out / "grasps").glob("*.h5"))) as f:
        assert f["grasps/qualities/oracle/object_in_gripper"].dtype == np.int8


def test_a_folder_left_by_a_run_killed_before_its_settings_is_new(tmp_path):
    out = tmp_path / "out"
    (out / ".acbins-relabel").mkdir(parents=True)
    claim_output(_src(tmp_path), out, overwrite=False)  # no refusal
    (out / "x.txt").write_text("x")
    with pytest.raises(RelabelRefused, match="not a relabel output"):
        claim_output(tmp_path / "src", out, overwrite=False)


def test_two_relabel_runs_on_one_output_cannot_both_run(tmp_path, capsys):
    src = _src(tmp_path)
    out = tmp_path / "out"
    with StoreLock(out, what="relabel output"):  # the first run holds it
        code, text = run_main(capsys, "relabel", src, "--out", out, "--judge", "oracle")
        assert code == 2, text
        assert "relabel output is in use by pid" in text and one_line(text)
        with pytest.raises(StoreLocked):
            run_relabel(src, tmp_path / "alias" / ".." / "out", judge="oracle")
    assert not out.exists()
