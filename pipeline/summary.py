"""The exit code of a pipeline run (codes: :mod:`acbins.errors`), the stage names failures are
recorded with, and what their run summaries share."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from acbins.errors import EXIT_FAILED, EXIT_OK

STAGE_PLAN = "plan"
STAGE_RENDER = "render"
STAGE_TRANSFORM = "transform"
STAGE_WRITE = "write"
STAGE_LABEL = "label"


@dataclass(frozen=True)
class FailedObject:
    """One object a run could not finish: its index and id, the stage and the error."""

    index: int
    id: str
    stage: str
    error: str


class RunSummary:
    """Mixin for the dataclass summaries of `render` and `label` (fields ``store``, ``failed``)."""

    @property
    def exit_code(self) -> int:
        return EXIT_FAILED if self.failed else EXIT_OK

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["store"] = str(self.store)
        d["exit_code"] = self.exit_code
        return d
