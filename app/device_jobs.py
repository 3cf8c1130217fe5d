"""Range columns of a running scan, seen through a tap and handed on as job items (device status: hardware.polling).

No widget and no Qt: these run in :class:`app.jobs.Jobs` workers; the controller
(:mod:`app.rig_controller`) starts them and turns their items into signals.
"""

from __future__ import annotations

import queue
from collections.abc import Generator
from dataclasses import dataclass
from typing import Any

import numpy as np

from hardware.protocols import ColumnCallback, Scanner
from hardware.status import Status


@dataclass(frozen=True)
class Column:
    """Range column ``k`` as it arrived: ``points`` (H, 3) float32 mm (NaN where invalid)."""

    k: int
    points: np.ndarray


class ColumnTap:
    """A scanner seen through a tap: every range column is also put in a thread-safe queue.

    The scanner calls its column callback from its own device thread, which
    must never touch Qt: the tap only queues the column, and :func:`tapped`
    (running in the job's worker) hands the queued columns on as job items,
    which reach the GUI thread through the job's queue (:mod:`app.jobs`).
    Everything else is the wrapped scanner's; the acquisition procedure does
    not know it is being watched.
    """

    def __init__(self, scanner: Scanner):
        self._scanner = scanner
        self._columns: queue.SimpleQueue[Column] = queue.SimpleQueue()

    def range_revolution(self, on_column: ColumnCallback | None = None) -> Status:
        def both(k: int, col: np.ndarray) -> None:
            self._columns.put(Column(int(k), col))
            if on_column is not None:
                on_column(k, col)
        return self._scanner.range_revolution(both)

    def drain(self) -> list[Column]:
        """The columns received since the last call, in arrival order (any thread)."""
        out: list[Column] = []
        while True:
            try:
                out.append(self._columns.get_nowait())
            except queue.Empty:
                return out

    def __getattr__(self, name: str) -> Any:
        return getattr(self._scanner, name)


def tapped(job: Generator[Any, Any, Any], tap: ColumnTap) -> Generator[Any, None, Any]:
    """Job: drive ``job``, yielding before each of its items (and at its end) the columns ``tap`` received.

    Closing this generator (a cancel) closes ``job``, which runs its
    ``finally`` blocks (the acquisition aborts the scanner there).
    """
    try:
        while True:
            try:
                item = next(job)
            except StopIteration as done:
                yield from tap.drain()
                return done.value
            yield from tap.drain()
            yield item
    finally:
        job.close()
