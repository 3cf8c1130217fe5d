"""The live selection's worker side: the reference curves, and the greedy steps let through one at a time.

:func:`live_greedy` is the ``selection`` job of :class:`app.selection_controller.SelectionController`;
a :class:`Gate` lets it take one step per :meth:`Gate.step`, or run on at a pace after :meth:`Gate.run`.
No Qt here: it runs in the job's thread.
"""

from __future__ import annotations

import threading
from collections.abc import Generator
from dataclasses import dataclass

import numpy as np

from core.errors import Cancelled
from core.selection import Measurability, Selection, Step, greedy, greedy_order, subset_ratios


@dataclass(frozen=True)
class Reference:
    """What every candidate gives, drawn behind the live curves.

    Attributes
    ----------
    surface : (H, W) bool, the pixels counted.
    diffuse_all, specular_all : ratios with every candidate.
    diffuse_curve, specular_curve : ratios of the greedy order continued over every candidate.
    n_lights : number of candidates.
    """

    surface: np.ndarray
    diffuse_all: float
    specular_all: float
    diffuse_curve: list[float]
    specular_curve: list[float]
    n_lights: int


class Gate:
    """Lets a worker advance one step per permit, or freely with a pace (thread-safe)."""

    def __init__(self, pace_s: float = 0.05):
        self.pace_s = pace_s
        self._cv = threading.Condition()
        self._free = False
        self._permits = 0
        self._open = False

    def run(self) -> None:
        with self._cv:
            self._free = True
            self._cv.notify_all()

    def step(self) -> None:
        with self._cv:
            self._free = False
            self._permits += 1
            self._cv.notify_all()

    def release(self) -> None:
        """Let a waiting worker go (it then sees its stop request)."""
        with self._cv:
            self._open = True
            self._cv.notify_all()

    def wait(self) -> None:
        """Block until the next step may be taken.

        Raises
        ------
        Cancelled once :meth:`release` was called (the run is being stopped).
        """
        with self._cv:
            while not (self._free or self._permits or self._open):
                self._cv.wait(0.1)
            if self._free:
                self._cv.wait_for(lambda: self._open, self.pace_s)
            elif self._permits:
                self._permits -= 1
            if self._open:
                raise Cancelled("selection stopped by the operator")


def live_greedy(meas: Measurability, tr: float, excluded: set[int],
                gate: Gate, prune: bool = True) -> Generator[Reference | Step, None, Selection]:
    """Job: the reference curves, then the greedy steps one per gate opening; returns the Selection."""
    n = meas.n_lights
    _, dcurve, scurve = greedy_order(meas)
    d_all, s_all = subset_ratios(meas, list(range(n)))
    yield Reference(meas.surface, d_all, s_all, dcurve, scurve, n)
    job = greedy(meas.without(excluded), tr, prune=prune)
    while True:
        gate.wait()
        try:
            step = next(job)
        except StopIteration as done:
            return done.value
        yield step
