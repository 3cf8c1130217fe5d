"""Puts the estimation into the main window: its controller, panel, maps view and pixel inspector.

:func:`add_estimation` is called once by :func:`app.main.build`; it adds the
docks (*Estimation* beside *Selection*, *Maps* beside the log, a tab each,
*Pixel inspector* to their right; the last two appear when there are maps to show),
an *Estimation* menu and the docks' entries in *View*, and follows the rig
controller's session.
"""

from __future__ import annotations

from typing import Any

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QDockWidget, QFrame, QScrollArea

from app.estimation_controller import EstimationController
from app.estimation_panel import EstimationPanel
from app.inspector import PixelInspector
from app.layout import Scrolled, fit_columns, maps_height
from app.maps_view import MapsView


def add_estimation(win: Any) -> EstimationController:
    """Add the estimation's controller (``win.estimation``) and widgets to the main window ``win``."""
    ctl = EstimationController(win.jobs, win.notifier, parent=win)
    win.estimation = ctl
    # ready (for a screenshot) once a session's results are shown
    win.ready_checks.append(lambda: ctl.session is None or bool(ctl.maps) or not ctl.session.result_folders())
    win.estimation_panel = EstimationPanel(ctl, win.jobs, store=win.settings)
    if win.settings.value("estimation"):
        win.estimation_panel.restore(win.settings.value("estimation"))
    win.maps_view = MapsView(ctl)
    win.inspector = PixelInspector(ctl)
    docks = {}
    for name, title, w in (("estimation", "Estimation", win.estimation_panel), ("maps", "Maps", win.maps_view),
                           ("inspector", "Pixel inspector", win.inspector)):
        d = QDockWidget(title, win)
        d.setObjectName(f"dock_{name}")
        # scrolled when squeezed: minimum sizes that add up past the window's make Qt grow the window and
        # lay it out again on every label change, each time rendering the 3-D view (seconds of stalls)
        if name == "estimation":            # a side panel: up and down only, never cut across
            area: QScrollArea = Scrolled(w)
        else:
            area = QScrollArea()
            area.setWidgetResizable(True)
            area.setFrameShape(QFrame.Shape.NoFrame)
            area.setWidget(w)
        d.setWidget(area)
        docks[name] = d
        win.docks[name] = d
    win.addDockWidget(Qt.DockWidgetArea.LeftDockWidgetArea, docks["estimation"])
    win.tabifyDockWidget(win.docks["selection"], docks["estimation"])
    win.docks["selection"].raise_()
    # the maps share the log's place (a tab each) and the inspector sits to their right.  (Letting the
    # left column run down to the status bar gave the maps more height, but then every label change in
    # the selection re-laid the window out and resized, so rendered, the 3-D view: the loop stalled.)
    win.splitDockWidget(win.docks["log"], docks["inspector"], Qt.Orientation.Horizontal)
    win.tabifyDockWidget(win.docks["log"], docks["maps"])
    # the maps and the inspector appear when there are maps to show (the 3-D view keeps its height until then)
    for name in ("maps", "inspector"):
        docks[name].hide()
    ctl.maps_changed.connect(lambda maps: _reveal(win, bool(maps)))
    win.maps_view.hovered.connect(win.inspector.follow)
    win.maps_view.clicked.connect(win.inspector.pin)
    win.rig.session_changed.connect(ctl.set_session)
    # new maps: the relit 3-D view re-reads the results folders
    relight = getattr(win, "relight", None)
    if relight is not None:
        ctl.finished.connect(lambda _result: relight.refresh())
    _menu(win, ctl)
    state = win.settings.value("window_state")         # the saved layout, now that these docks exist
    if state is not None:
        win.restoreState(state)
    return ctl


def _reveal(win: Any, has_maps: bool) -> None:
    """Show the maps and the inspector when maps arrive after a time without (once per arrival)."""
    if has_maps and not getattr(win, "_maps_shown", False):
        for name in ("maps", "inspector"):
            win.docks[name].show()
        win.docks["maps"].raise_()
        win.resizeDocks([win.docks["maps"]], [maps_height(win)], Qt.Orientation.Vertical)
        fit_columns(win)
        win.resizeDocks([win.docks["maps"], win.docks["inspector"]], [2 * win.width() // 3, win.width() // 3],
                        Qt.Orientation.Horizontal)
    win._maps_shown = has_maps


def _menu(win: Any, ctl: EstimationController) -> None:
    m = win.menuBar().addMenu("&Estimation")
    win.actions["estimate"] = win._action(m, "&Estimate", win.estimation_panel.run, "Ctrl+E")
    win.actions["cancel_estimate"] = win._action(m, "&Cancel estimation", ctl.cancel, "Ctrl+Shift+E")
    win.actions["residuals"] = win._action(m, "&Residuals of the shown maps", ctl.compute_residuals)
    view = getattr(win, "view_menu", None)
    if view is not None:
        for name in ("estimation", "maps", "inspector"):
            view.addAction(win.docks[name].toggleViewAction())
