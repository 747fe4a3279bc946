"""Fault injection, in-place split: `acbins split STORE` (no --out) replaces the store it names,
through a symlink too, and a crash at any moment leaves the store reachable at its path or a
journal that the next command completes, saying so; work folders of a killed split are removed.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest
from curate_helpers import assert_valid
from faults_helpers import one_line, run_main
from pipeline_helpers import make_source
from store_factory import make_store

import acbins.store as S
from acbins.curate.operations import split_store
from acbins.store import swap
from acbins.store.lineage import store_identity
from acbins.store.lock import StoreLock


class _Killed(BaseException):
    """Stands for SIGKILL: no ``except Exception`` or clean-up code of acbins handles it."""


def _splits(path):
    return S.open(path).objects.split.tolist()


def _hidden(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_in_place_split_through_a_symlink_replaces_the_store_it_names(tmp_path, capsys):
    fs = make_store(tmp_path / "real.zarr", n_objects=6)
    os.symlink(fs.path, tmp_path / "link.zarr")
    code, text = run_main(capsys, "split", tmp_path / "link.zarr", "--test", "0.5", "--seed", "3")
    assert code == 0, text
    assert (tmp_path / "link.zarr").is_symlink()  # still the user's link, to the same store
    assert os.readlink(tmp_path / "link.zarr") == str(fs.path)
    assert _splits(fs.path).count("test") == 3
    assert S.open(fs.path).attrs.lineage[-1].options["in_place"] is True
    assert _hidden(tmp_path) == []  # no .link.zarr.*.replaced, no work folder
    assert_valid(fs.path)


# every step of each way (the exchange swaps in one step: it has no "moved old")
@pytest.mark.parametrize("mode,step", [
    ("exchange", "journal"), ("exchange", "swapped"), ("exchange", "removed old"),
    ("two renames", "journal"), ("two renames", "moved old"), ("two renames", "swapped"),
    ("two renames", "removed old"),
])
def test_a_split_killed_at_any_step_is_completed_by_the_next_command(
        tmp_path, monkeypatch, mode, step):
    fs = make_store(tmp_path / "a.zarr", n_objects=6)
    old = _splits(fs.path)
    if mode == "two renames":  # a file system without renameat2(RENAME_EXCHANGE)
        monkeypatch.setattr(swap, "_exchange", lambda a, b: False)

    def hook(name):
        if name == step:
            raise _Killed

    monkeypatch.setattr(swap, "_step_hook", hook)
    with pytest.raises(_Killed):
        split_store(fs.path, test=0.5, by="object", seed=11)
    monkeypatch.setattr(swap, "_step_hook", None)
    if mode == "exchange":
        assert (fs.path / "zarr.json").is_file()  # reachable at its path at every moment
    assert swap.pending(fs.path)
    # the next command (here a reader, as `acbins stats` opens it) completes the swap
    with pytest.warns(swap.StoreRecovered, match="completed"):
        new = _splits(fs.path)
    assert new != old and new.count("test") == 3
    assert not swap.pending(fs.path) and _hidden(tmp_path) == []
    assert_valid(fs.path)


def test_work_folders_of_a_split_killed_while_building_are_removed(tmp_path, monkeypatch):
    fs = make_store(tmp_path / "a.zarr", n_objects=4)
    before = store_identity(fs.path)
    h = "0123456789abcdef" * 2
    for name in (f".a.zarr.{h}.split", f"..a.zarr.{h}.split.{h}.creating"):
        (tmp_path / name / "c").mkdir(parents=True)
    (tmp_path / ".a.zarr.notes").mkdir()  # not a name acbins makes: kept
    with pytest.warns(swap.StoreRecovered, match="removed 2 work folder"):
        with StoreLock(fs.path):  # what every writing command takes first
            pass
    assert _hidden(tmp_path) == [".a.zarr.notes"]
    assert store_identity(fs.path) == before


def test_a_store_killed_between_two_renames_is_put_back_not_made_anew(tmp_path, capsys):
    """The worst moment, for real: SIGKILL with the store moved away (two-rename mode); then
    `acbins stats` finds it again, and a split runs on it (no "no zarr store here")."""
    fs = make_store(tmp_path / "a.zarr", n_objects=6)
    script = textwrap.dedent(f"""
        import os, signal
        from acbins.store import swap
        from acbins.curate.operations import split_store
        swap._exchange = lambda a, b: False
        def hook(name):
            if name == "moved old":
                os.kill(os.getpid(), signal.SIGKILL)
        swap._step_hook = hook
        split_store({str(fs.path)!r}, test=0.5, by="object", seed=5)
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == -9, r.stderr
    assert not fs.path.exists() and swap.pending(fs.path)
    # `render` at that path finds the store again instead of making a fresh one there (it
    # then refuses it: made with other settings than these)
    src = make_source(tmp_path / "src", categories=("Box",), n_grasps=6)
    with pytest.warns(swap.StoreRecovered, match="completed"):
        code, text = run_main(capsys, "render", src, "--out", fs.path, "--views", "2",
                              "--no-progress")
    assert code == 2 and "store exists with different" in text, text
    assert S.open(fs.path).n_objects == 6
    code, text = run_main(capsys, "stats", fs.path)
    assert code == 0, text
    assert _splits(fs.path).count("test") == 3 and _hidden(tmp_path) == []
    code, text = run_main(capsys, "split", fs.path, "--test", "0.5", "--seed", "6")
    assert code == 0, text
    assert_valid(fs.path)


def test_split_seed_minus_one_is_refused_like_renders(tmp_path, capsys):
    fs = make_store(tmp_path / "a.zarr", n_objects=4)
    before = store_identity(fs.path)
    code, text = run_main(capsys, "split", fs.path, "--test", "0.5", "--seed", "-1")
    assert code == 2 and "--seed: must be greater than or equal to 0" in text, text
    assert one_line(text) and store_identity(fs.path) == before
