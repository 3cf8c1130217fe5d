"""Progress of long jobs.

Long computations are generators that yield :class:`Progress` and return
their result; :func:`run` drives one to completion with an optional callback
(the CLI prints, the GUI's worker emits a signal) and a cancel check between
steps.
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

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
