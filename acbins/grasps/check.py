"""Relabel an Acronym-style folder with the oracle and compare with the folder's own labels
(`acbins check-labels`): how a user learns what the oracle is worth on their data."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from acbins.errors import SourceError
from acbins.grasps.agreement import Agreement, confusion
from acbins.grasps.oracle import GraspOracle
from acbins.sources.acronym import load_mesh, read_grasp_file
from acbins.sources.folder import list_grasp_files, object_id


@dataclass
class CheckReport:
    """Agreement per object and overall, and the objects that could not be checked."""

    agreement: Agreement
    failures: dict[str, str] = field(default_factory=dict)  # object id -> "path: reason"
    friction: float = 1.0

    def as_dict(self) -> dict:
        return {
            "friction": self.friction,
            **self.agreement.as_dict(),
            "failures": dict(self.failures),
        }


def check_source(
    root: str | Path,
    *,
    friction: float = 1.0,
    limit: int | None = None,
    on_object: Callable[[str, bool], None] | None = None,
) -> CheckReport:
    """Label every grasp of every file under ``root/grasps`` with :class:`GraspOracle` (on the
    scaled mesh, object frame) and compare with the file's own success labels.

    A file or mesh that cannot be read is recorded in ``failures`` and the others go on.
    ``on_object(id, ok)`` is called after each object (for progress bars).
    """
    files = list_grasp_files(root)[:limit]
    per_object = {}
    failures: dict[str, str] = {}
    for path in files:
        oid = object_id(path)
        try:
            source = read_grasp_file(path, root=root)
            mesh = load_mesh(source)
            predicted = GraspOracle(mesh, friction=friction).label(source.transforms)
            per_object[oid] = confusion(predicted, source.success)
        except SourceError as err:
            failures[oid] = str(err)
        except Exception as err:  # one bad object must not stop the others
            failures[oid] = f"{path}: {type(err).__name__}: {err}"
        if on_object is not None:
            on_object(oid, oid not in failures)
    return CheckReport(Agreement(per_object), failures, friction)
