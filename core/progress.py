"""Progress of long jobs.

Long computations are generators that yield :class:`Progress` and return
their result; :func:`run` drives one to completion with an optional callback
(the CLI prints, the GUI's worker emits a signal) and a cancel check between
steps; :class:`Ahead` starts one on a thread, to be joined by the job that needs it.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Generator, Mapping
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from core.errors import Cancelled

T = TypeVar("T")


@dataclass(frozen=True)
class Progress:
    """One step of a long job: ``done`` of ``total`` units of ``stage``.

    ``partial``: results ready so far (for example the maps a finished
    estimation stage made), for a viewer to show before the job ends.
    """

    stage: str
    done: int
    total: int
    partial: Mapping[str, Any] | None = field(default=None, compare=False, repr=False)

    @property
    def fraction(self) -> float:
        return 1.0 if self.total <= 0 else min(1.0, self.done / self.total)


Job = Generator[Progress, None, T]


def relay(job: Generator[Any, None, T], each: Callable[[Any], Any] | None = None) -> Generator[Any, None, T]:
    """Drive ``job`` from inside another job: yield ``each(item)`` for every item (nothing where it is None).

    Like ``yield from job`` with a filter or a translation of the items
    (another stage name, only the :class:`Progress` items); returns the job's
    result, and closing this generator closes ``job``.
    """
    try:
        while True:
            try:
                item = next(job)
            except StopIteration as stop:
                return stop.value
            out = item if each is None else each(item)
            if out is not None:
                yield out
    finally:
        job.close()


def only_progress(item: Any) -> Progress | None:
    """``each`` for :func:`relay`: pass the :class:`Progress` items, drop the rest."""
    return item if isinstance(item, Progress) else None


def run(job: Generator[Any, None, T], on_progress: Callable[[Progress], None] | None = None,
        should_stop: Callable[[], bool] | None = None) -> T:
    """Drive a job generator; return its result.

    Raises
    ------
    Cancelled when ``should_stop()`` turns true between two steps (the
    generator is closed, so its ``finally`` blocks run).
    """
    try:
        while True:
            p = next(job)
            if on_progress is not None and isinstance(p, Progress):
                on_progress(p)
            if should_stop is not None and should_stop():
                job.close()
                raise Cancelled("stopped by the operator")
    except StopIteration as stop:
        return stop.value


class Ahead(Generic[T]):
    """A job run to completion on a thread of its own from now on, while this thread does other work.

    ``yield from ahead.join()`` then yields the job's newest :class:`Progress` as it comes and
    returns its result (raising its error); :meth:`stop` closes the job at its next step and waits
    for it (a cancel, or an error elsewhere).  Whatever the job reads must not be computed on the
    other thread meanwhile: the caller computes what both need first.
    """

    def __init__(self, job: Generator[Any, None, T], name: str = "job") -> None:
        self._stop = threading.Event()
        self._last: Progress | None = None
        self._result: T | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, args=(job,), name=f"ahead-{name}", daemon=True)
        self._thread.start()

    def _run(self, job: Generator[Any, None, T]) -> None:
        try:
            self._result = run(job, self._keep, self._stop.is_set)
        except BaseException as e:          # noqa: BLE001 - handed to the joining thread
            self._error = e

    def _keep(self, p: Progress) -> None:
        self._last = p

    def join(self, poll_s: float = 0.05) -> Generator[Progress, None, T]:
        """Job: the newest progress every ``poll_s`` s until the job ends (its last one too, if it ended before);
        its result.  Closed early, stops it."""
        shown = None
        try:
            while True:
                self._thread.join(poll_s)
                ended = not self._thread.is_alive()      # before reading: an ended job's last progress
                p = self._last
                if p is not None and p is not shown:
                    shown = p
                    yield p
                if ended:
                    break
        finally:
            self.stop()
        if self._error is not None:
            raise self._error
        return self._result  # type: ignore[return-value]

    def stop(self) -> None:
        """Close the job at its next step and wait for it (at once if it has ended)."""
        self._stop.set()
        self._thread.join()
