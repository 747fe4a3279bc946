"""The defects acbins validate reports, the tolerances it allows, and the helpers every check
shares (:mod:`acbins.store.validate`)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import zarr
from zarr.storage import LocalStore

from acbins.store import layout

# float32 storage of float64 inputs: errors ~1e-7; these bounds are far above that and far
# below any real mistake (a wrong frame moves a grasp by centimetres and radians).
RIGID_TOL = 1e-3
QUAT_NORM_TOL = 1e-3
TRANSLATION_TOL = 1e-4  # m
ROTATION_TOL = 1e-3  # max abs difference of rotation matrix entries
# A label may differ from the one recomputed here where the approach lies this close (in bin
# widths) to a bin edge, or this close to a pole (sin pitch), where float32 rounding of the
# stored quaternion decides the side.
EDGE_TOL = 1e-4
POLE_TOL = 1e-3
MAX_LISTED = 5  # object indices quoted per defect

# The per-object arrays every store has, in the order the writer hashes them for its
# done-record; arrays added by later minor versions follow (hashed when written).
CORE = (
    "grasps/pose",
    "grasps/success",
    "views/camera_pose",
    "views/points",
    "views/n_points",
    "views/grasps",
)
SINCE = {"grasps/source_index": (1, 1), layout.OBJECT_SEED: layout.SEED_SINCE}  # array -> the
# format version that added it


@dataclass(frozen=True)
class Defect:
    """One thing wrong with a store: ``where`` names the array, record or object, ``what``
    says what is wrong. ``index`` is the object index where one object is concerned."""

    where: str
    what: str
    index: int | None = None

    def __str__(self) -> str:
        return f"{self.where}: {self.what}"


def _zopen(path: Path, name: str) -> zarr.Array | None:
    try:
        return zarr.open_array(LocalStore(path, read_only=True), path=name, mode="r")
    except (OSError, ValueError, KeyError, TypeError):  # absent, a group, or bad metadata
        return None


def _listed(idx: Iterable[int]) -> str:
    idx = list(idx)
    more = f" and {len(idx) - MAX_LISTED} more" if len(idx) > MAX_LISTED else ""
    return ", ".join(map(str, idx[:MAX_LISTED])) + more


def _count(where: str, what: str, n: int, total: int, index: int) -> list[Defect]:
    return [Defect(where, f"{what} ({n} of {total})", index)] if n else []
