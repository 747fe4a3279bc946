"""What ``acbins train --out P`` may write into: a new or empty folder, or an acbins run folder.

A run folder is recognised by what :class:`acbins.model.train.Trainer` writes into it: a
checkpoint ``last.pt``, or a ``config.json`` holding the run's ``train`` and ``model``
sections (a run stopped before its first checkpoint). Any other non-empty folder holds the
user's files and is refused (the trainer would overwrite its ``config.json`` and append to its
``metrics.jsonl``), as is a run folder that is, contains or is inside the store it reads
(:mod:`acbins.outputs`).
"""

from __future__ import annotations

import json
from pathlib import Path

from acbins.outputs import refuse_foreign_folder, refuse_overlap

RUN_CONFIG = "config.json"
RUN_CHECKPOINT = "last.pt"


def is_run_folder(path: str | Path) -> bool:
    """Whether ``path`` is a folder that an acbins training run wrote (see the module)."""
    p = Path(path)
    if (p / RUN_CHECKPOINT).is_file():
        return True
    try:
        doc = json.loads((p / RUN_CONFIG).read_bytes())
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and isinstance(doc.get("train"), dict) and "model" in doc


def check_run_folder(out: str | Path, store: str | Path) -> None:
    """Refuse (:class:`acbins.outputs.OutputError`) a run folder ``out`` that overlaps the
    ``store`` or that is a non-empty folder but not an acbins run; before anything is written."""
    refuse_overlap(out, [store], what="run folder")
    refuse_foreign_folder(out, is_ours=is_run_folder, what="acbins run folder")
