"""The pixel inspector's side of the estimation controller: the ``inspect`` job and the values at a pixel.

:class:`PixelInspection` is a mixin of :class:`app.estimation_controller.EstimationController` (its jobs,
session, shown folder and maps): once maps show, :func:`core.estimation.inspection_job` classifies every
pixel's observations in a worker (one at a time: one asked for while another runs starts when it ends), adds
the coverage counts to the maps, and :meth:`PixelInspection.pixel` answers the pixel inspector.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from app.jobs import Jobs
from app.notify import Notifier
from app.workers import background
from core.errors import Cancelled
from core.estimation import Inspection, PixelObservations, inspection_job, value_at
from core.session import Session


class PixelInspection:
    """The ``inspect`` job and the per-pixel answers of an EstimationController (which provides the attributes)."""

    jobs: Jobs
    notifier: Notifier
    session: Session | None
    results: str
    maps: dict[str, np.ndarray]
    inspection: Inspection | None
    _pending: tuple[Session, str, dict[str, np.ndarray]] | None
    inspection_changed: Any
    show_folder: Callable[[str], bool]
    _set_maps: Callable[[dict[str, np.ndarray]], None]

    def _inspect(self, session: Session, results: str, maps: dict[str, np.ndarray]) -> None:
        if self.jobs.busy("inspect"):                 # cancelled above: starts again once that one ended
            if self._pending is None:
                self.jobs.running.connect(self._retry_inspect)
            self._pending = (session, results, maps)
            return
        self.jobs.start("inspect", lambda: background(inspection_job(session, results, maps)),
                        on_result=lambda r: self._inspected(r, session, results),
                        on_error=lambda e: self._inspect_failed(e, session, results))

    def _retry_inspect(self, kind: str, on: bool) -> None:
        if kind == "inspect" and not on and self._pending is not None:
            self.jobs.running.disconnect(self._retry_inspect)
            (session, results, maps), self._pending = self._pending, None
            if session is self.session and results == self.results:
                self._inspect(session, results, maps)

    def _inspected(self, insp: Inspection, session: Session, results: str) -> None:
        if session is not self.session or results != self.results or self.jobs.busy("estimate"):
            return
        self.inspection = insp
        self._set_maps({**self.maps, "diffuse count": insp.diffuse_count, "specular count": insp.specular_count})
        self.inspection_changed.emit(insp)

    def _inspect_failed(self, exc: BaseException, session: Session, results: str) -> None:
        """The pixel inspector's job failed (it starts when maps show): said once; if its folder went meanwhile
        (two messages: "summary is missing", "is gone"), the maps' read again says what became of it, once."""
        if isinstance(exc, Cancelled):
            return
        if session is self.session and results == self.results and not (session.root / results).joinpath(
                "albedo.exr").is_file():
            return self.show_folder(results)        # (no albedo: the maps' read shows none, and starts no inspector)
        self.notifier.report(exc, once=True)

    def values_at(self, h: int, k: int) -> dict[str, tuple[float, ...]]:
        """Every shown map's value at pixel (h, k), by name ({} outside the image)."""
        if not self.maps:
            return {}
        shape = next(iter(self.maps.values())).shape
        if not (0 <= h < shape[0] and 0 <= k < shape[1]):
            return {}
        return {name: value_at(img, h, k) for name, img in self.maps.items()}

    def pixel(self, h: int, k: int) -> PixelObservations | None:
        """The inspector's observations of pixel (h, k); None before the classification is ready or outside."""
        if self.inspection is None:
            return None
        try:
            return self.inspection.pixel(h, k)
        except IndexError:
            return None
