"""Which of the window's actions and buttons can run now; the others are disabled, their tooltip saying what they need.

Each entry of :func:`needs` is the reason an action cannot run in the window's current state (no
session, no range scan, no texture, no selected light, no maps, a device not connected, a job running),
or ``""`` when it can.  :class:`Availability` applies it to the menu entries and the panels' buttons
whenever that state changes (they had stayed enabled, and each refused in one line when pressed).
The controllers still refuse what they are asked in a wrong state (a test or a script may call them).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from PySide6.QtCore import QObject
from PySide6.QtGui import QAction
from PySide6.QtWidgets import QMenu, QWidget

from app.device_actions import DEVICE_JOBS, MOVES, running
from app.rig_controller import SESSION_WRITERS

#: jobs that write the session's captures (an estimation reads them)
CAPTURE_WRITERS = ("range", "capture")


def _first(*checks: tuple[bool, str]) -> str:
    """The reason of the first check that holds (``""`` when none does)."""
    return next((why for bad, why in checks if bad), "")


def needs(win: Any) -> dict[str, str]:
    """Action name -> what it needs before it can run (``""``: it can run now)."""
    rig, jobs, sel, est = win.rig, win.jobs, win.selection, win.estimation
    s = rig.session
    device_jobs = running(jobs)                                  # as RigController._idle refuses
    moving = running(jobs, DEVICE_JOBS)          # what a homing or a light move waits for: not a selection's CPU
    writing = [k for k in SESSION_WRITERS if jobs.busy(k)]
    capturing = [k for k in CAPTURE_WRITERS if jobs.busy(k)]

    def wait(kinds: list[str]) -> tuple[bool, str]:
        return bool(kinds), f"waits for the {' and '.join(kinds)} job to end (or cancel it)"

    devices = (rig.scanner is None or rig.mover is None,
               "needs the scanner and the light mover connected (device panel, Connect)")
    no_session = (s is None, "needs a session: run a range scan or open one (Session > Open)")
    # (read from what the window holds, never from the folder: it may have gone while open)
    no_range = (rig.scan_points is None, "needs the session's range scan (Scan > Range scan)")
    estimating = wait(["estimate"] if jobs.busy("estimate") else [])
    no_textures = (s is not None and not s.lights, "needs captured textures (Scan > Capture selected lights)")
    return {
        "connect": _first(wait([k for k in DEVICE_JOBS if jobs.busy(k)])),
        "home": _first(devices, wait(moving)),
        "range": _first(devices, wait(device_jobs)),
        "move": _first((rig.mover is None, "needs the light mover connected (device panel, Connect)"),
                       wait(moving)),
        "capture": _first(devices, wait(device_jobs), no_session, no_range,
                          (not sel.lights, "needs selected lights: run the selection (Selection > Run)")),
        "resume": _first((not rig.pending, "nothing to resume: no scan or capture was interrupted"),
                         devices, wait(device_jobs)),
        "new": _first(wait(writing)),
        "open": _first(wait(writing)),
        "recent": _first(wait(writing), (not win.recent(), "nothing yet: the sessions opened are listed here")),
        "save_as": _first(no_session, wait(running(jobs, ignore=MOVES))),
        "export": _first(no_session),
        "step": _first(no_session, no_range),
        "run": _first(no_session, no_range),
        "stop": _first((not (jobs.busy("selection") or jobs.busy("predict")), "nothing to stop: no selection runs")),
        "cancel": _first((not jobs.busy(), "nothing to cancel: no job runs")),
        "estimate": _first(no_session, no_range, no_textures, estimating, wait(capturing)),
        "cancel_estimate": _first((not jobs.busy("estimate"), "nothing to cancel: no estimation runs")),
        "residuals": _first(no_session, no_textures,
                            (not est.maps, "needs parameter maps: estimate first (Estimation > Estimate)"),
                            estimating, wait(["residuals"] if jobs.busy("residuals") else [])),
        "difference": _first(no_session, (win.estimation_panel.diff_a.count() < 2,
                                             "needs two results folders to compare")),
    }


class Availability(QObject):
    """Keeps the window's actions and buttons enabled exactly when they can run (see :func:`needs`).

    ``targets`` : action name -> the QActions and buttons that run it.
    """

    def __init__(self, win: Any, targets: dict[str, list[QAction | QWidget]]):
        super().__init__(win)
        self.win, self.targets = win, targets
        self.tips = {id(t): t.toolTip() for ts in targets.values() for t in ts if isinstance(t, QWidget)}
        self.reasons: dict[str, str] = {}
        for menu in win.menuBar().findChildren(QMenu):
            menu.setToolTipsVisible(True)           # a disabled entry's tooltip says what it needs
        rig, sel, est = win.rig, win.selection, win.estimation
        update: Callable[..., None] = lambda *_: self.update()    # noqa: E731
        for sig in (win.jobs.running, rig.session_changed, rig.devices_changed, rig.resumable, sel.step,
                    sel.steps_replaced, sel.finished, est.maps_changed, est.folders_changed):
            sig.connect(update)
        self.update()

    def update(self) -> None:
        """Enable what can run; a disabled one's tooltip (and status tip) says what it needs."""
        self.reasons = needs(self.win)
        for name, ts in self.targets.items():
            why = self.reasons[name]
            for t in ts:
                t.setEnabled(not why)
                if isinstance(t, QAction):
                    t.setToolTip(why or t.text().replace("&", ""))
                    t.setStatusTip(why)
                else:
                    t.setToolTip(why or self.tips.get(id(t), ""))


def install(win: Any) -> Availability:
    """The window's :class:`Availability`, over its menu entries and the panels' buttons (``win.availability``)."""
    a, d, sc, sp, ep = win.actions, win.devices, win.scan, win.selection_panel, win.estimation_panel
    targets: dict[str, list[QAction | QWidget]] = {
        "connect": [d.connect_scanner_button, d.connect_mover_button],
        "home": [a["home"], d.home_button], "range": [a["range"], sc.range_row.start],
        "move": [d.move_button], "capture": [a["capture"], sc.capture_row.start],
        "resume": [a["resume"], sc.resume_button], "new": [a["new"]], "open": [a["open"]],
        "recent": [win.recent_menu.menuAction()],
        "save_as": [a["save_as"]], "export": [a["export"]],
        "step": [a["step"], sp.step_button], "run": [a["run"], sp.run_button], "stop": [a["stop"], sp.stop_button],
        "cancel": [a["cancel"]], "estimate": [a["estimate"], ep.row.start],
        "cancel_estimate": [a["cancel_estimate"]], "residuals": [a["residuals"], ep.residuals_row.start],
        "difference": [ep.diff_button],
    }
    win.availability = Availability(win, targets)
    return win.availability
