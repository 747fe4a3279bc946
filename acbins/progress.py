"""How long-running library and pipeline calls report progress: a callback, never a UI.

``progress(done, total, note)`` is called after each unit of work (an object), in the order
units finish; ``note`` is a short text (an object id, a rate). The CLI turns it into a rich
progress bar (:func:`acbins.cli.console.progress_callback`); scripts may log it or pass None.
"""

from __future__ import annotations

from collections.abc import Callable

Progress = Callable[[int, int, str], None]
