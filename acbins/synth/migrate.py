"""``python -m acbins.synth.migrate DIR --judge oracle|physics``: name the labels of a folder an
older ``acbins synth`` wrote for the judge that made them.

Before labels were named for their judge, synth wrote its oracle's (or, with ``--judge
physics``, MuJoCo's) labels where Acronym keeps FleX's, ``grasps/qualities/flex``, and the
files did not say which judge it was: only the user who ran synth knows, hence ``--judge``.
Each such file (:func:`acbins.sources.acronym.legacy_synth_note` recognises them: a ``flex``
group holding only ``object_in_gripper`` and a mesh in synth's OBJ format) is rewritten with
the group renamed to ``oracle`` or ``mujoco`` and the judge recorded, as synth writes it now;
any other file (a real Acronym file) is left alone. Each file is rewritten beside itself and
renamed into place. A store rendered from the folder before keeps its ``quality`` setting
(``flex``); render it again (``--overwrite``) to record the right name.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import h5py

from acbins.errors import SourceError
from acbins.grasps.judges import QUALITY as JUDGE_QUALITY
from acbins.sources.acronym import (
    QUALITIES_ROOT,
    SUCCESS_QUALITY_ATTR,
    legacy_synth_note,
    read_grasp_file,
)
from acbins.sources.folder import list_grasp_files

USAGE = "usage: python -m acbins.synth.migrate DIR --judge oracle|physics"


def migrate_folder(root: str | Path, judge: str) -> list[Path]:
    """Rename the ``flex`` labels of every older synth file under ``root/grasps`` to
    ``judge``'s quality group (see the module); returns the files rewritten."""
    if judge not in JUDGE_QUALITY:
        raise ValueError(f"--judge must be one of {sorted(JUDGE_QUALITY)}, got {judge!r}")
    quality = JUDGE_QUALITY[judge]
    done = []
    for path in list_grasp_files(root):
        try:
            gf = read_grasp_file(path, root)
        except SourceError:
            continue  # not readable: not ours to touch
        if legacy_synth_note(gf) is None:
            continue
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            shutil.copyfile(path, tmp)
            with h5py.File(tmp, "r+") as f:
                f.move(f"{QUALITIES_ROOT}/flex", f"{QUALITIES_ROOT}/{quality}")
                g = f[f"{QUALITIES_ROOT}/{quality}"]
                g.attrs["judge"] = quality
                g.attrs["parameters"] = json.dumps(
                    {"writer": "acbins synth (older; migrated)", "judge": judge},
                    sort_keys=True)
                f.attrs[SUCCESS_QUALITY_ATTR] = quality
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        done.append(path)
    return done


def main(argv: list[str] | None = None) -> int:
    """Command line: ``DIR --judge oracle|physics``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 3 or args[1] != "--judge":
        print(USAGE, file=sys.stderr)
        return 2
    try:
        done = migrate_folder(args[0], args[2])
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"renamed the labels of {len(done)} file(s) to "
          f"grasps/qualities/{JUDGE_QUALITY[args[2]]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
