"""Helpers of the fault-injection suite (tests/test_faults_*.py): the ``acbins`` console entry
point run in this process (its exit code and what it printed), and file-tree snapshots to show
that a refused command left a user's files exactly as they were."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest


def run_main(capsys: pytest.CaptureFixture, *args: str | os.PathLike) -> tuple[int, str]:
    """``acbins ARGS`` through the console script's ``main`` (which turns acbins' errors into
    one line and exit code 2): (exit code, stdout + stderr with whitespace squashed, so rich's
    line wrapping does not split the phrases a test looks for)."""
    from acbins.cli.app import main

    argv = sys.argv
    sys.argv = ["acbins", *map(str, args)]
    code = 0
    try:
        main()
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    finally:
        sys.argv = argv
    out = capsys.readouterr()
    return code, " ".join((out.out + out.err).split())


def tree(root: str | Path) -> dict[str, str]:
    """Every file under ``root`` (relative path -> sha256 of its bytes; symlinks by target)."""
    root = Path(root)
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_symlink():
            out[rel] = "-> " + os.readlink(p)
        elif p.is_file():
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def one_line(text: str) -> bool:
    """Whether a command's output is an error message, not a Python traceback."""
    return "Traceback" not in text and "error" in text.lower()


@contextlib.contextmanager
def read_only(path: Path):
    """``path`` and everything under it refuse writes: the kernel's immutable attribute when
    root (permission bits do not stop root), else the permission bits; skips the test where
    neither works (the read-only disks of the fault and reliability suites)."""
    if os.geteuid() == 0:
        if shutil.which("chattr") is None:
            pytest.skip("running as root and no chattr: nothing here makes a folder read-only")
        undo = ["chattr", "-R", "-i", str(path)]
        on = subprocess.run(["chattr", "-R", "+i", str(path)], capture_output=True, text=True)
        if on.returncode != 0:
            subprocess.run(undo, capture_output=True)
            pytest.skip(f"cannot make a folder read-only as root here: {on.stderr.strip()}")
    else:
        subprocess.run(["chmod", "-R", "a-w", str(path)], check=True)
        undo = ["chmod", "-R", "u+w", str(path)]
    try:
        with pytest.raises(OSError) as e:
            (path / ".probe").write_bytes(b"x")
        assert e.value.errno in (errno.EPERM, errno.EACCES, errno.EROFS)
        yield
    finally:
        subprocess.run(undo, check=True)
