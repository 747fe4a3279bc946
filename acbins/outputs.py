"""Output safety: the checks every command that writes runs before it writes or deletes anything.

Three rules, one function each, so that every writing command (synth, render, label, train,
show, and the curation and export commands) applies them the same way:

* :func:`refuse_overlap` - an output that *is*, *contains* or *is inside* one of the command's
  inputs is refused (``acbins synth DIR --meshes DIR/meshes --overwrite`` would otherwise delete
  the meshes it was asked to read). Paths are compared resolved (symlinks followed), so an alias
  is no way around it.
* :func:`refuse_foreign_folder` - a folder that exists, is not empty and is not recognisably the
  command's own kind of output (an acbins store, an acbins run folder) is refused: it holds the
  user's files.
* :func:`remove_owned` - ``--overwrite`` removes only the entries the command's output format
  owns (for a store: its root ``zarr.json`` and its top-level groups), never the folder itself
  and never anything else in it; the caller first checks that the folder is its own kind
  (:func:`refuse_foreign_folder`).

A typical writing command (see :func:`acbins.store.writer.create_store` for the store's)::

    from acbins.outputs import refuse_overlap, refuse_foreign_folder
    refuse_overlap(out, inputs=[store_path], what="export")
    refuse_foreign_folder(out, is_ours=lambda p: (p / "manifest.json").is_file(),
                          what="export folder")

Only the standard library and :mod:`acbins.errors` are imported (core module).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Iterable
from pathlib import Path

from acbins.errors import PathError


class OutputError(PathError):
    """An output was refused before anything was written: ``str(err)`` is
    ``"<path>: <reason>"``. The CLI prints it as one line, exit code 2."""


def resolved(path: str | Path) -> Path:
    """``path`` made absolute with every symlink of its existing part followed (what the file
    system will actually touch); a missing tail is kept as given."""
    return Path(os.path.realpath(Path(path).expanduser()))


def overlap(a: str | Path, b: str | Path) -> str | None:
    """How the paths ``a`` and ``b`` overlap once resolved: ``"is"`` (the same place),
    ``"contains"`` (``b`` is inside ``a``), ``"is inside"`` (``a`` is inside ``b``), or None."""
    ra, rb = resolved(a), resolved(b)
    if ra == rb:
        return "is"
    if rb.is_relative_to(ra):
        return "contains"
    if ra.is_relative_to(rb):
        return "is inside"
    return None


def refuse_overlap(
    outputs: str | Path | Iterable[str | Path],
    inputs: Iterable[str | Path | None],
    *,
    what: str = "output",
) -> None:
    """Raise :class:`OutputError` when any of ``outputs`` (the paths a command writes or may
    delete) is, contains or is inside any of ``inputs`` (the paths it reads; None entries are
    skipped). Call it before anything is written or deleted. ``what`` names the output in the
    message (``"store"``, ``"run folder"``)."""
    outs = [outputs] if isinstance(outputs, str | Path) else list(outputs)
    for out in outs:
        for inp in inputs:
            if inp is None:
                continue
            how = overlap(out, inp)
            if how is not None:
                raise OutputError(
                    out,
                    f"the {what} {how} the input {inp}; writing it would overwrite or delete "
                    "what is being read. Choose an output outside the inputs",
                )


def is_empty_dir(path: str | Path) -> bool:
    """Whether ``path`` is a folder with nothing in it."""
    try:
        with os.scandir(path) as it:
            return next(it, None) is None
    except (FileNotFoundError, NotADirectoryError):
        return False


def refuse_foreign_folder(
    path: str | Path, *, is_ours: Callable[[Path], bool], what: str
) -> None:
    """Raise :class:`OutputError` when ``path`` exists and is neither an empty folder nor, by
    ``is_ours(path)``, the command's own kind of output (``what``: "acbins store", "acbins run
    folder"). A missing path passes (the command creates it)."""
    p = Path(path)
    if not p.exists() and not p.is_symlink():
        return
    if not p.is_dir():
        raise OutputError(p, f"exists and is not a folder; refusing to write an {what} there")
    if is_empty_dir(p) or is_ours(p):
        return
    raise OutputError(
        p,
        f"is a folder that is not empty and not an {what}; refusing to write into it (its "
        "files are not acbins'). Choose a new or empty folder",
    )


def foreign_entries(path: str | Path, owned: Iterable[str]) -> list[str]:
    """Names of the entries directly in folder ``path`` that are not in ``owned`` (hidden
    entries starting with ``.`` included), sorted."""
    keep = set(owned)
    with os.scandir(path) as it:
        return sorted(e.name for e in it if e.name not in keep)


def remove_owned(path: str | Path, owned: Iterable[str]) -> list[str]:
    """Delete the entries named in ``owned`` directly inside folder ``path`` (files or folders),
    nothing else, and return the names removed. The folder itself stays. Call it only after
    checking that ``path`` is the command's own kind of output."""
    p = Path(path)
    removed = []
    for name in owned:
        if "/" in name or name in ("", ".", ".."):
            raise ValueError(f"an owned entry is one name directly in the folder, got {name!r}")
        e = p / name
        if e.is_dir() and not e.is_symlink():
            shutil.rmtree(e)
        elif e.exists() or e.is_symlink():
            e.unlink()
        else:
            continue
        removed.append(name)
    return removed


def remove_stale_work(out: str | Path, kind: str) -> list[str]:
    """Delete the hidden work folders ``.<name>.<32 hex>.<kind>`` beside ``out`` (what a
    killed command building ``out`` left: ``creating``, ``exporting``) and return their names.
    Call it only while holding ``out``'s lock (:class:`acbins.store.lock.StoreLock`), so that
    no live command's work folder is among them."""
    import re

    p = Path(out).absolute()
    pat = re.compile(rf"^\.{re.escape(p.name)}\.[0-9a-f]{{32}}\.{re.escape(kind)}$")
    gone = []
    try:
        entries = sorted(p.parent.iterdir())
    except FileNotFoundError:
        return gone
    for e in entries:
        if pat.match(e.name) and e.is_dir() and not e.is_symlink():
            shutil.rmtree(e, ignore_errors=True)
            gone.append(e.name)
    return gone


def enclosing_zarr(path: str | Path) -> Path | None:
    """The nearest folder above ``path`` (resolved; ``path`` itself when it is a folder) that
    holds a ``zarr.json``: the zarr store or group ``path`` would land inside, or None."""
    p = resolved(path)
    for d in [p, *p.parents] if p.is_dir() else p.parents:
        if (d / "zarr.json").is_file():
            return d
    return None


def refuse_file_output(
    path: str | Path, *, overwrite: bool, what: str = "file", inputs: Iterable[str | Path] = ()
) -> Path:
    """The file-output rule (a checkpoint, an HTML page): refuse, before any work, a ``path``
    that is a folder (with or without ``overwrite``), that lies inside a zarr store (its
    metadata or shards), or that exists while ``overwrite`` is off; then
    :func:`check_writable_file`. An existing file among ``inputs`` (rewriting what is read) is
    allowed only with ``overwrite``, since the caller writes a temporary file and renames it."""
    p = Path(path)
    if p.is_dir():
        raise OutputError(p, f"is a folder; refusing to write the {what} over it (with or "
                          "without --overwrite). Give a file name")
    store = enclosing_zarr(p)
    if store is not None:
        raise OutputError(p, f"is inside the zarr store {store}; refusing to write the {what} "
                          "there (it would damage the store). Choose a path outside it")
    if (p.exists() or p.is_symlink()) and not overwrite:
        same = any(overlap(p, i) == "is" for i in inputs)
        raise OutputError(p, f"exists{' (it is the input)' if same else ''}; refusing to "
                          f"overwrite it. Give a new name, or --overwrite to replace it")
    return check_writable_file(p, what=what)


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` on a hidden temporary file beside ``path`` and rename it into place
    (never a half-written ``path``); the temporary file is removed whatever happens."""
    p = Path(path)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        os.replace(tmp, p)
    finally:
        if tmp.exists() or tmp.is_symlink():
            tmp.unlink()
    return p


def check_writable_file(path: str | Path, *, what: str = "file") -> Path:
    """Refuse, before any work, a file output whose folder is missing, not a folder or not
    writable, or which is itself a folder; returns the path. (The error is one sentence, not a
    traceback from deep inside the writer.)"""
    p = Path(path)
    if p.is_dir():
        raise OutputError(p, f"is a folder; give the {what}'s file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(p, f"cannot write the {what}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(p, f"cannot write the {what}: folder {parent} is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputError(p, f"cannot write the {what}: the file exists and is read-only")
    return p


__all__ = [
    "OutputError",
    "atomic_write",
    "check_writable_file",
    "enclosing_zarr",
    "foreign_entries",
    "is_empty_dir",
    "overlap",
    "refuse_file_output",
    "refuse_foreign_folder",
    "refuse_overlap",
    "remove_owned",
    "remove_stale_work",
    "resolved",
]
