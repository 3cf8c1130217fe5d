"""Progress on stderr for the command line."""

from __future__ import annotations

import sys
import time

from core.progress import Progress


class StderrProgress:
    """Callback printing ``stage: done/total (pct)`` to stderr.

    On a terminal the line is redrawn in place; otherwise one line is printed
    per stage and at most every ``interval`` seconds.
    """

    def __init__(self, interval: float = 1.0, stream=None):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.interval = interval
        self._last = 0.0
        self._stage: str | None = None

    def __call__(self, p: Progress) -> None:
        now = time.monotonic()
        new_stage = p.stage != self._stage
        finished = p.total > 0 and p.done >= p.total
        if not (new_stage or finished or now - self._last >= (0.1 if self.tty else self.interval)):
            return
        if new_stage and self.tty and self._stage is not None:
            self.stream.write("\n")
        self._stage = p.stage
        self._last = now
        text = f"{p.stage}: {p.done}/{p.total} ({100 * p.fraction:.0f}%)"
        if self.tty:
            self.stream.write("\r" + text + ("\n" if finished else ""))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
