"""Exit codes of the pipeline's commands, the stage names failures are recorded with, and what
their run summaries share."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

STAGE_PLAN = "plan"
STAGE_RENDER = "render"
STAGE_TRANSFORM = "transform"
STAGE_WRITE = "write"
STAGE_LABEL = "label"

EXIT_OK = 0  # every object is done
EXIT_USAGE = 2  # refused: bad options, a store made with other settings, a store in use, ...
EXIT_FAILED = 3  # some objects failed; each is recorded in the store, the others are written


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
