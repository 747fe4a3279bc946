"""Errors that name the file and what is wrong with it."""

from __future__ import annotations

from pathlib import Path

# Exit codes of every command (the CLI's, in one place).
EXIT_OK = 0  # everything asked is done
EXIT_INCOMPLETE = 1  # the command ran, and lists what it could not do or what is wrong: objects
# synth could not build or check-labels could not check, the defects validate found
EXIT_USAGE = 2  # refused: bad options or input, a store made with other settings, in use, ...
EXIT_FAILED = 3  # a pipeline run: some objects failed; each is recorded, the others are written
EXIT_INTERRUPTED = 130  # Ctrl-C (training saved where it stopped)


class AcbinsError(Exception):
    """Base class of the errors acbins raises on purpose; the CLI prints one as a single
    ``error:`` line and exits with :data:`EXIT_USAGE`."""


class UsageError(AcbinsError, ValueError):
    """Options that do not go together, or a value a command cannot use."""


class PathError(AcbinsError, ValueError):
    """An error about one file or folder: ``str(err)`` is ``"<path>: <reason>"``, so a user
    sees at once which file and what is wrong with it. Picklable across Dask workers."""

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")

    def __reduce__(self):
        return (type(self), (self.path, self.reason))


class SourceError(PathError):
    """A source file (grasp file, mesh) is missing, unreadable or holds invalid data."""


def validation_message(err: Exception, names: dict[str, str] | None = None) -> str:
    """One sentence for a pydantic ``ValidationError`` (duck-typed: anything with
    ``errors()``), without pydantic's layout and documentation links: ``"--views: must be >= 1
    (got 0)"``. ``names`` maps a field (dotted location) to what the user typed, e.g. a CLI
    option. Anything else gives ``str(err)``."""
    errors = getattr(err, "errors", None)
    if not callable(errors):
        return str(err)
    parts = []
    for e in errors(include_url=False):
        loc = ".".join(str(x) for x in e.get("loc", ()))
        name = (names or {}).get(loc, loc or "value")
        msg = str(e.get("msg", "invalid")).removeprefix("Value error, ")
        msg = msg.replace("Input should be ", "must be ")
        got = f" (got {e['input']!r})" if "input" in e and e.get("type") != "value_error" else ""
        parts.append(f"{name}: {msg}{got}")
    return "; ".join(parts) or str(err)
