"""Progress of the command line's jobs on stderr: a rich bar on a terminal, plain lines in a log."""

from __future__ import annotations

import sys
import time
from collections.abc import Generator
from typing import Any, TextIO, TypeVar

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, TaskID, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.progress import Progress as Bars

from core.progress import Progress, run

T = TypeVar("T")


class LineProgress:
    """Callback printing ``stage: done/total (pct)``, one line per stage and at most every ``interval`` s."""

    def __init__(self, stream: TextIO, interval: float = 1.0):
        self.stream = stream
        self.interval = interval
        self._last = 0.0
        self._stage: str | None = None

    def __call__(self, p: Progress) -> None:
        now = time.monotonic()
        finished = p.total > 0 and p.done >= p.total
        if not (p.stage != self._stage or finished or now - self._last >= self.interval):
            return
        self._stage, self._last = p.stage, now
        self.stream.write(f"{p.stage}: {p.done}/{p.total} ({100 * p.fraction:.0f}%)\n")
        self.stream.flush()


class _BarProgress:
    """Callback feeding one rich bar per stage (rate and time left)."""

    def __init__(self, bars: Bars):
        self.bars = bars
        self.tasks: dict[str, TaskID] = {}

    def __call__(self, p: Progress) -> None:
        task = self.tasks.get(p.stage)
        if task is None:
            task = self.tasks[p.stage] = self.bars.add_task(p.stage, total=max(p.total, 1))
        self.bars.update(task, completed=p.done, total=max(p.total, 1))


def run_with_progress(job: Generator[Any, None, T], stream: TextIO | None = None) -> T:
    """Run a job, showing its progress on ``stream`` (stderr): bars on a terminal, lines otherwise."""
    stream = stream or sys.stderr
    if not stream.isatty():
        return run(job, LineProgress(stream))
    columns = (TextColumn("{task.description:<20}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TimeRemainingColumn())
    with Bars(*columns, console=Console(file=stream)) as bars:
        return run(job, _BarProgress(bars))
