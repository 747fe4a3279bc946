"""Exit codes of the pipeline's commands, and what their run summaries share."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

EXIT_OK = 0  # every object is done
EXIT_USAGE = 2  # refused: bad options, a store made with other settings, a store in use, ...
EXIT_FAILED = 3  # some objects failed; each is recorded in the store, the others are written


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
