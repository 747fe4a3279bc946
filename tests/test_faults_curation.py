"""Fault injection, curation: a corrupt shard of a parent is never linked into a new store
(select, merge, split --out refuse, naming it); `stats` warns about it; work folders of a
killed select/export are removed by the next one; a full disk names the output's file."""

from __future__ import annotations

import errno
import os

import pytest
from curate_helpers import assert_nothing_written
from faults_helpers import one_line, run_main
from store_factory import make_store

from acbins.curate.export import export_store
from acbins.curate.operations import SelectFilters, select_store
from acbins.store import integrity
from acbins.store.errors import StoreWriteError

HEX = "0123456789abcdef" * 2


def _flip(path, offset=40, n=8):
    b = bytearray(path.read_bytes())
    for k in range(n):
        b[offset + k] ^= 0xFF
    path.write_bytes(bytes(b))


@pytest.fixture
def corrupt(tmp_path):
    """A store whose object 1 has 8 bytes flipped in its views/points shard (size unchanged,
    so only the crc32c tells)."""
    fs = make_store(tmp_path / "a.zarr", n_objects=3)
    f = integrity.data_shard_paths(fs.path, 1, ["views/points"])["views/points"]
    _flip(f)
    return fs, f


@pytest.mark.parametrize("command", ["select", "merge", "split"])
def test_a_corrupt_parent_shard_is_refused_naming_it(corrupt, tmp_path, capsys, command):
    fs, bad = corrupt
    out = tmp_path / "c.zarr"
    args = {
        "select": ["select", fs.path, "--out", out],
        "merge": ["merge", fs.path, make_store(tmp_path / "b.zarr", n_objects=1).path,
                  "--out", out],
        "split": ["split", fs.path, "--test", "0.5", "--out", out],
    }[command]
    code, text = run_main(capsys, *args)
    assert code == 2, text
    assert "is corrupt" in text and str(bad) in text and "crc32c" in text and one_line(text)
    assert_nothing_written(out)


def test_stats_warns_about_a_shard_that_fails_its_check(corrupt, capsys):
    fs, bad = corrupt
    code, text = run_main(capsys, "stats", fs.path)
    assert code == 0, text
    assert "object 1" in text and "done but broken" in text and "crc32c" in text
    assert str(bad) in text
    code, text = run_main(capsys, "stats", fs.path, "--quick")  # sizes only: not seen
    assert code == 0 and "done but broken" not in text, text


def test_work_folders_of_a_killed_select_and_export_are_removed(tmp_path):
    fs = make_store(tmp_path / "a.zarr", n_objects=3)
    for name in (f".c.zarr.{HEX}.creating", f".e.{HEX}.exporting"):
        (tmp_path / name / "objects").mkdir(parents=True)
    (tmp_path / ".c.zarr.mine").mkdir()  # not acbins' name: kept
    s = select_store(fs.path, tmp_path / "c.zarr", SelectFilters(split="train"))
    assert any("removed 1 work folder" in n for n in s.notes)
    export_store(fs.path, tmp_path / "e", format="webdataset")
    hidden = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("."))
    assert hidden == [".c.zarr.mine"]


def test_a_full_disk_names_the_outputs_file_not_the_parents(tmp_path, monkeypatch):
    fs = make_store(tmp_path / "a.zarr", n_objects=3)

    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device", src, None, dst)

    monkeypatch.setattr(os, "link", full)
    out = tmp_path / "full.zarr"
    with pytest.raises(StoreWriteError) as e:
        select_store(fs.path, out, SelectFilters())
    msg = str(e.value)
    assert f"while writing {out}/" in msg and str(fs.path) + "/" not in msg, msg
    assert_nothing_written(out)
