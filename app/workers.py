"""How the window's long computations run in their workers: below the window's priority, their progress throttled.

:func:`background` drives a ``core`` job generator at a lower niceness (:func:`lower_priority`) and passes on
its progress at most every :data:`PROGRESS_INTERVAL_S` per stage (:class:`Throttle`), with the maps of finished
stages as :class:`Partial` items when asked (:func:`with_partials`).  No Qt here: it runs in the job's thread.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Generator
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.estimation import partial_maps
from core.progress import Progress

#: how much nicer than the window the workers run
NICE = 10
#: shortest time between two progress updates of one stage, s
PROGRESS_INTERVAL_S = 0.25
#: what a worker yields instead of a progress held back (ignored by the window)
TICK = object()


@dataclass(frozen=True)
class Partial:
    """Maps a stage of a running estimation made, by map name (job item)."""

    stage: str
    maps: dict[str, np.ndarray]


def lower_priority(nice: int = NICE) -> int | None:
    """Run the calling thread (and the threads it starts) ``nice`` steps below the window's (Linux; else no-op).

    The estimation's worker and its ray-casting threads fill both cores; at the
    window's priority they took the GUI thread's turns for up to a second.
    Returns the previous niceness (None when it could not be changed).
    """
    try:
        tid = threading.get_native_id()
        before = os.getpriority(os.PRIO_PROCESS, tid)
        os.setpriority(os.PRIO_PROCESS, tid, min(19, before + nice))
        return before
    except (AttributeError, OSError):
        return None


def restore_priority(before: int | None) -> None:
    """Give the (pool) thread its niceness back, where allowed (raising it needs privileges)."""
    if before is not None:
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), before)


class Throttle:
    """Passes a Progress on when its stage changes, when it is complete, or ``interval_s`` after the last one.

    A progress bar repaints at once on every new value, and with the 3-D view
    every repaint composes the whole window (docs/gui.md).  The ones held
    back are replaced by :data:`TICK`, so the job still yields (and can be
    cancelled) as often as before.
    """

    def __init__(self, interval_s: float = PROGRESS_INTERVAL_S):
        self.interval_s = interval_s
        self._last: tuple[str, float] | None = None

    def __call__(self, item: Any) -> Any:
        if not isinstance(item, Progress):
            return item
        now = time.monotonic()
        if self._last is None or item.stage != self._last[0] or item.done >= item.total \
                or now - self._last[1] >= self.interval_s:
            self._last = (item.stage, now)
            return item
        return TICK


def background(job: Generator[Any, None, Any], *, partials: bool = False) -> Generator[Any, None, Any]:
    """Drive ``job`` at a lower priority (:func:`lower_priority`), its progress throttled (:class:`Throttle`).

    ``partials``: after a Progress carrying maps, also yield a :class:`Partial` of them.
    """
    before = lower_priority()
    throttle = Throttle()
    try:
        while True:
            try:
                item = next(job)
            except StopIteration as done:
                return done.value
            yield throttle(item)
            if partials and isinstance(item, Progress) and item.partial:
                yield Partial(item.stage, partial_maps(item.partial))
    finally:
        job.close()
        restore_priority(before)


def with_partials(job: Generator[Any, None, Any]) -> Generator[Any, None, Any]:
    """:func:`background` with the maps of finished stages (:class:`Partial`)."""
    return background(job, partials=True)
