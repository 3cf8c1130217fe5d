"""Estimation, residuals and the results' maps of the current session, in workers.

:class:`EstimationController` runs :func:`core.estimation.estimate_job` (with the settings
``reflectscan estimate`` uses) as the ``estimate`` job; the maps its stages hand over
(``Progress.partial``) are shown at once, and when it ends the maps are read back from the
written files, so the window shows what is on disk.  A cancelled or failed run shows the
previous results again.  The coverage counts and the pixel inspector's classification come from
the ``inspect`` job (:func:`core.estimation.inspection_job`, :mod:`app.pixel_inspection`); residuals
(:func:`core.relight.session_residuals`) run as the ``residuals`` job.  No numerics here.
docs/gui.md, "Estimation, parameter maps and the pixel inspector".
"""

from __future__ import annotations

import logging
import os
from typing import Any

import numpy as np
from PySide6.QtCore import QObject, Signal

from app.gone import gone
from app.jobs import Jobs
from app.notify import Notifier
from app.pixel_inspection import PixelInspection
from app.workers import Partial, background, with_partials
from core.errors import Cancelled, InvalidInput, ResultsMismatch
from core.estimation import (
    DEFAULT_METHOD,
    Estimation,
    Inspection,
    checked_maps_job,
    estimate_job,
)
from core.estimation.remarks import remarks
from core.relight.residuals import residuals_job
from core.session import Session
from core.session.provenance import InputsCheck
from core.session.results import absent_map
from core.textlist import names

log = logging.getLogger("reflectscan.app")
#: jobs that write the session's textures: no estimation while one runs
WRITERS = ("range", "capture")
#: what the window adds to a remark of the estimation (core.estimation.remarks), by kind
REMARK_HINTS = {"unseen_shadows": "; the pixel inspector shows them as shadowed"}


class EstimationController(PixelInspection, QObject):
    """The current session's estimation, its results folders and their maps.

    Signals
    -------
    maps_changed(dict) : the maps to show now, by name (replaces the previous ones).
    inspection_changed(object) : the :class:`core.estimation.Inspection` of the shown folder, or None.
    finished(Estimation) : an estimation ended and its folder is shown.
    folders_changed(list) : the session's results folders.
    notice_changed(str) : :attr:`notice` changed.

    Attributes
    ----------
    notice : what to say of the shown maps: that they are stale (a light re-captured, added or removed since
        they were estimated; :class:`core.session.provenance.InputsCheck`), or "".
    """

    maps_changed = Signal(object)
    inspection_changed = Signal(object)
    finished = Signal(object)
    folders_changed = Signal(object)
    notice_changed = Signal(str)

    def __init__(self, jobs: Jobs, notifier: Notifier, parent: QObject | None = None):
        super().__init__(parent)
        self.jobs, self.notifier = jobs, notifier
        self.session: Session | None = None
        self.results = "results"
        self.maps: dict[str, np.ndarray] = {}
        self.inspection: Inspection | None = None
        self.difference: tuple[str, str] | None = None
        self._pending: tuple[Session, str, dict[str, np.ndarray]] | None = None
        self._run_maps: dict[str, np.ndarray] = {}
        self._maps_next: tuple[Session, str, tuple[str, str] | None] | None = None
        self._maps_gen = 0                            # counts the maps asked for: only the last are shown
        self.notice = ""
        self._shown_from: tuple[Any, str] | None = None   # (session root, folder) of the maps read and shown

    # ---------------------------------------------------------- session
    def set_session(self, session: Session | None) -> None:
        """Use ``session`` and show its results at once (``results``, else its first results folder)."""
        if session is None or self.session is None or session.root != self.session.root:
            self.jobs.cancel("estimate")
            self.jobs.cancel("residuals")
            self.difference = None
        self.session = session
        folders = self.folders()
        self.results = "results" if "results" in folders or not folders else \
            next((f for f in folders if f != "ground_truth"), folders[0])
        self.folders_changed.emit(folders)
        self.show_folder(self.results)

    def folders(self) -> list[str]:
        """The session's results folders (those holding a parameter map)."""
        return self.session.result_folders() if self.session is not None else []

    def show_folder(self, results: str) -> bool:
        """Read the maps of ``results`` in a worker (``maps`` job) and show them (none if it has none).

        An unreadable folder is one message and no maps.  A newer request replaces one still reading.
        False when there is no session.
        """
        self.jobs.cancel("inspect")
        self.results = results
        self.inspection = None
        self.inspection_changed.emit(None)
        if self.session is None:
            self._set_maps({})
            return False
        session, difference = self.session, self.difference
        self._maps_gen += 1
        gen = self._maps_gen
        if self.jobs.busy("maps"):
            self._maps_next = (session, results, difference)
            self.jobs.cancel("maps")
            return True
        self.jobs.start("maps", checked_maps_job, session, results, difference,
                        on_result=lambda maps: self._maps_read(maps, session, results, gen),
                        on_error=self._maps_failed, on_end=self._maps_ended)
        return True

    def _maps_read(self, read: tuple[dict[str, np.ndarray], InputsCheck], session: Session, results: str,
                   gen: int) -> None:
        if gen != self._maps_gen or session is not self.session or results != self.results:
            return                                    # a newer request (or an estimation) came meanwhile
        maps, check = read
        if not maps and self._shown_from == (session.root, results):   # they went while shown: say so, once
            folder = session.root / results
            why = absent_map(folder) if os.path.lexists(folder) else "is gone (removed or moved outside the window)"
            self.notifier.report(InvalidInput(f"{folder}: {why}; its maps are no longer shown"))
        elif not maps and (problem := gone(session, f"the maps of {results} are not shown")) is not None:
            self.notifier.report(problem, once=True)        # another folder picked on a session gone: not silent
        self._shown_from = (session.root, results) if maps else None
        self._set_notice(check.message() if maps and check.stale else "")
        self._set_maps(maps)
        if maps and session.lights:
            self._inspect(session, results, maps)

    def _maps_failed(self, exc: BaseException) -> None:
        if isinstance(exc, Cancelled):
            return
        self._set_notice("")
        self.notifier.report(exc, once=isinstance(exc, ResultsMismatch))   # maps of other geometry: said once
        if self.difference is not None:              # the difference asked for: the maps again without it
            self.difference = None
            self.show_folder(self.results)
        else:
            self._set_maps({})

    def _maps_ended(self) -> None:
        pending, self._maps_next = self._maps_next, None
        if pending is not None and pending[0] is self.session and pending[1] == self.results:
            self.difference = pending[2]
            self.show_folder(pending[1])

    def _set_notice(self, notice: str) -> None:
        if notice != self.notice:
            self.notice = notice
            if notice:
                log.warning("%s", notice)
            self.notice_changed.emit(notice)

    def _set_maps(self, maps: dict[str, np.ndarray]) -> None:
        self.maps = maps
        self._shown_from = self._shown_from if maps else None     # no maps shown: none can go
        self.maps_changed.emit(dict(maps))

    # ------------------------------------------------------- estimation
    def run(self, method: str = DEFAULT_METHOD, results: str = "results", **settings: Any) -> bool:
        """Start the estimation (``settings``: fields of :class:`core.estimation.EstimateSettings`).

        False (and one message) when there is no session, or a scan or capture is running.
        """
        problem = InvalidInput("no session: scan and capture, or open a session first") if self.session is None \
            else gone(self.session, "the estimation is not started")
        if problem is not None:
            self.notifier.report(problem)
            return False
        busy = [k for k in ("estimate", *WRITERS) if self.jobs.busy(k)]
        if busy:
            self.notifier.report(InvalidInput(f"cannot estimate now: the {' and '.join(busy)} job is running"))
            return False
        session = self.session
        self._run_maps = {}
        self._maps_gen += 1                            # the maps still being read are not shown over the run's
        self.jobs.cancel("maps")
        self.jobs.cancel("inspect")
        log.info("estimating %s (%s) into %s", session.root, method, results)
        self.jobs.start("estimate", lambda: with_partials(estimate_job(session, method, results, **settings)),
                        on_item=lambda item: self._partial(item, session),
                        on_result=lambda r: self._estimated(r, session), on_error=lambda e: self._failed(e, session))
        return True

    def cancel(self) -> None:
        """Stop the estimation at its next progress step; the previous results stay."""
        self.jobs.cancel("estimate")

    def _partial(self, item: Any, session: Session) -> None:
        # a run of a session no longer shown (cancelled when another opened) may still deliver what it queued
        if isinstance(item, Partial) and session is self.session:
            # the running job's maps only: never its albedo beside another run's Ks
            self.jobs.cancel("inspect")
            self.inspection = None
            self._run_maps = {**self._run_maps, **item.maps}
            self._set_maps(dict(self._run_maps))

    def _estimated(self, result: Estimation, session: Session) -> None:
        s = result.summary
        log.info("estimated %d light(s) %s: albedo %.1f %%, specular %.1f %% of %d pixels; wrote %s",
                 len(s["lights"]), names(s["lights"]), 100 * s["coverage"]["diffuse_ratio"],
                 100 * s["coverage"]["specular_ratio"], s["pixels"], result.folder)
        for kind, remark in remarks(s).items():
            log.info("%s%s", remark, REMARK_HINTS.get(kind, ""))
        if session is self.session:
            self.results = result.folder.name
            self.folders_changed.emit(self.folders())
            self.show_folder(self.results)
        self.finished.emit(result)

    def _failed(self, exc: BaseException, session: Session) -> None:
        self.notifier.report(exc)
        if session is self.session:
            self.show_folder(self.results)             # what is on disk: the previous results

    # ---------------------------------------------- residuals, difference
    def compute_residuals(self) -> bool:
        """Re-render the captured textures from the shown folder's maps; show the residuals when written."""
        if self.session is None or not self.maps:
            self.notifier.report(InvalidInput("no results to compare with the captures: estimate first"))
            return False
        if self.jobs.busy("residuals"):
            return False
        if (problem := gone(self.session, "the residuals are not written")) is not None:
            self.notifier.report(problem)
            return False
        session, results = self.session, self.results
        self.jobs.start("residuals", lambda: background(residuals_job(session, results)),
                        on_result=lambda files: self._residuals_done(files, session, results),
                        on_error=self.notifier.report)
        return True

    def _residuals_done(self, files: list, session: Session, results: str) -> None:
        log.info("wrote %d residual map(s) in %s", len(files) - 1, session.root / results / "residuals")
        if session is self.session and results == self.results:
            self.show_folder(results)

    def show_difference(self, a: str, b: str) -> bool:
        """Add the map ``sum_RGB |albedo_a - albedo_b|`` (Fig. 11) to the shown maps (read in the ``maps`` job)."""
        if self.session is None:
            return False
        self.difference = (a, b)
        return self.show_folder(self.results)
