"""The run folder's checkpoint format: a file that loads without executing code.

A checkpoint (``last.pt``, ``best.pt``) is a ``torch.save`` of a plain dict read back with
``torch.load(weights_only=True)``, which unpickles tensors, numbers, strings, lists and dicts
only: a crafted file whose pickle would call a function is refused before it runs. Every
non-tensor field (model and training configuration, bin spec, the store's identity, the
position in training) travels as one JSON string, ``meta``; the tensors are ``model`` (the
state dict), ``optimizer`` (its state dict) and ``rng`` (generator states).

``format`` is checked on load: a newer format is refused with the version this code reads.
Format 1 (acbins before this module: the same content with the metadata as Python objects)
loads through the same safe path when its pickle holds plain types only; otherwise it is
refused with the command that converts it, once, from a trusted copy
(``python -m acbins.model.checkpoint convert OLD NEW --trust``).
"""

from __future__ import annotations

import json
import pickle
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from acbins.errors import AcbinsError
from acbins.outputs import OutputError, atomic_write, refuse_file_output

FORMAT = 2
READS = (1, 2)
META_KEYS = (
    "model_config", "train_config", "bin_spec", "store", "epoch", "step", "batch_in_epoch",
    "best",
)  # fmt: skip


class CheckpointError(AcbinsError):
    """A checkpoint that cannot be loaded safely: unknown format, code in its pickle, missing
    fields."""


@dataclass
class Checkpoint:
    """What a checkpoint holds: ``meta`` (JSON-able: configs, bin spec, store identity,
    position), the model's and optimizer's state dicts and the RNG states."""

    meta: dict[str, Any]
    model: dict[str, torch.Tensor]
    optimizer: dict[str, Any] | None = None
    rng: dict[str, torch.Tensor] | None = None


def save(ck: Checkpoint, path: str | Path) -> Path:
    """Write ``ck`` to ``path`` atomically (a temporary file renamed: never a half-written
    checkpoint)."""
    path = Path(path)
    payload: dict[str, Any] = {
        "format": FORMAT,
        "meta": json.dumps(ck.meta, allow_nan=True),
        "model": ck.model,
    }
    if ck.optimizer is not None:
        payload["optimizer"] = ck.optimizer
    if ck.rng is not None:
        payload["rng"] = ck.rng
    if path.is_dir():
        raise CheckpointError(f"{path}: is a folder; a checkpoint is a file")
    return atomic_write(path, lambda tmp: torch.save(payload, tmp))


def load(path: str | Path, map_location: str | torch.device = "cpu") -> Checkpoint:
    """Read a checkpoint safely (``weights_only=True``). Raises :class:`CheckpointError` for a
    file whose pickle asks for code, an unknown or newer format, or missing fields."""
    path = Path(path)
    try:
        with warnings.catch_warnings():
            # a foreign plain pickle says so in a warning first; the refusal below is the message
            warnings.filterwarnings("ignore", message="Detected pickle protocol")
            raw = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(
            f"{path}: refused: its pickle asks for more than tensors and plain values, so "
            f"loading it could run code ({_first_line(exc)}). If it is an acbins run you "
            f"trust (format 1, older acbins), convert it once: python -m "
            f"acbins.model.checkpoint convert {path} NEW.pt --trust"
        ) from None
    except (OSError, RuntimeError, EOFError) as exc:
        raise CheckpointError(f"{path}: not a readable checkpoint: {_first_line(exc)}") from None
    if not isinstance(raw, dict) or "format" not in raw:
        raise CheckpointError(f"{path}: not an acbins checkpoint (no format field)")
    fmt = raw["format"]
    if not isinstance(fmt, int) or fmt not in READS:
        newer = isinstance(fmt, int) and fmt > FORMAT
        raise CheckpointError(
            f"{path}: checkpoint format {fmt!r} "
            + ("is newer than this acbins reads" if newer else "is unknown")
            + f" (it reads {', '.join(map(str, READS))}); "
            + ("upgrade acbins" if newer else "is this an acbins run?")
        )
    if fmt == 1:
        meta = {k: raw[k] for k in META_KEYS if k in raw}
    else:
        try:
            meta = json.loads(raw["meta"])
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f"{path}: unreadable metadata: {exc}") from None
    missing = [k for k in ("model_config", "bin_spec", "store") if k not in meta]
    if missing or "model" not in raw:
        raise CheckpointError(f"{path}: missing {', '.join(missing or ['model'])}")
    from acbins.model.run_guard import meta_problem

    problem = meta_problem(meta)
    if problem is not None:  # a damaged or edited file: one sentence, never a traceback later
        raise CheckpointError(f"{path}: {problem}; the checkpoint is damaged or was edited, "
                              "refusing it")
    return Checkpoint(meta, raw["model"], raw.get("optimizer"), raw.get("rng"))


def convert(old: str | Path, new: str | Path, *, trust: bool = False) -> Path:
    """Rewrite a format-1 checkpoint in the current format. Only with ``trust``: the old file
    is unpickled without restriction, which runs whatever code it holds."""
    if not trust:
        raise CheckpointError(
            f"{old}: converting unpickles the file without restriction; pass --trust only for "
            "a file you made or trust"
        )
    raw = torch.load(old, map_location="cpu", weights_only=False)
    if not isinstance(raw, dict) or raw.get("format") != 1:
        raise CheckpointError(f"{old}: not a format-1 acbins checkpoint")
    meta = json.loads(json.dumps({k: raw[k] for k in META_KEYS if k in raw}, default=_plain))
    return save(Checkpoint(meta, raw["model"], raw.get("optimizer"), raw.get("rng")), new)


def weights_only(src: str | Path, dst: str | Path) -> Path:
    """A copy of checkpoint ``src`` without its optimizer and RNG state: about a third of the
    size, loads for sampling and evaluation like the original, cannot be resumed (the run's
    ``--resume`` refuses it and says why)."""
    ck = load(src)
    return save(Checkpoint(ck.meta, ck.model), dst)


def _plain(x: Any) -> Any:
    if hasattr(x, "tolist"):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"cannot write {type(x).__name__} as JSON")


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


USAGE = (
    "usage: python -m acbins.model.checkpoint convert OLD.pt NEW.pt --trust [--overwrite]\n"
    "       python -m acbins.model.checkpoint weights IN.pt OUT.pt [--overwrite]  (no "
    "optimizer/RNG state)\n"
    "OUT must be a new file (--overwrite replaces a file), never a folder or inside a store"
)


def main(argv: list[str] | None = None) -> int:
    """``python -m acbins.model.checkpoint convert OLD NEW --trust`` or ``weights IN OUT``; OUT
    follows :func:`acbins.outputs.refuse_file_output` (new, or ``--overwrite`` for a file)."""
    args = list(sys.argv[1:] if argv is None else argv)
    trust = "--trust" in args
    overwrite = "--overwrite" in args
    args = [a for a in args if a not in ("--trust", "--overwrite")]
    if len(args) != 3 or args[0] not in ("convert", "weights"):
        print(USAGE, file=sys.stderr)
        return 2
    try:
        refuse_file_output(args[2], overwrite=overwrite, what="checkpoint", inputs=[args[1]])
    except OutputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        if args[0] == "weights":
            out = weights_only(args[1], args[2])
        else:
            out = convert(args[1], args[2], trust=trust)
    except CheckpointError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
