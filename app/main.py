"""The main window, and :func:`build` that puts it together around its devices.

``python -m app`` (its options and ``main()``) is :mod:`app.launch`.

The window receives its controllers (and through them its devices): nothing
is global.  Layout: the 3-D view in the centre; docks for devices, scan,
selection, candidates, coverage and log; a problem bar above the view that
shows the notifier's message with the actions it offers (reconnect, re-home,
resume).
"""

from __future__ import annotations

import contextlib
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from PySide6.QtCore import QSettings, Qt
from PySide6.QtGui import QAction, QCloseEvent, QKeySequence
from PySide6.QtWidgets import (
    QApplication,
    QDockWidget,
    QFileDialog,
    QMainWindow,
    QMenu,
    QVBoxLayout,
    QWidget,
)

from app.availability import install as install_availability
from app.candidates import CandidatePanel
from app.coverage import CoveragePanel
from app.estimation_ui import add_estimation
from app.jobs import Jobs
from app.layout import Scrolled, default_layout, fit_columns
from app.notify import Notifier
from app.panels import DevicePanel, LogPanel, ScanPanel, SelectionPanel
from app.problem_bar import ProblemBar
from app.rig_controller import RigController
from app.selection_controller import SelectionController
from app.view3d import SceneView

if TYPE_CHECKING:
    from hardware.protocols import LightMover, Scanner

log = logging.getLogger("reflectscan.app")
MAX_RECENT = 8
#: jobs the window asks about before a close cancels them, and what the cancel leaves
ASK_ON_CLOSE = {"range": "the range revolution is not kept", "capture": "the textures captured so far are kept",
                "estimate": "the previous results stay", "residuals": "the residuals are not written",
                "save_as": "no copy is made", "export": "nothing is exported"}


class MainWindow(QMainWindow):
    """The ReflectScan window.

    Parameters
    ----------
    rig, selection : the controllers (they hold the devices and the session).
    jobs, notifier : the shared job runner and error notifier.
    settings : where the layout, ports, thresholds and recent sessions live.
    """

    def __init__(self, rig: RigController, selection: SelectionController, jobs: Jobs, notifier: Notifier,
                 settings: QSettings, parent: QWidget | None = None):
        super().__init__(parent)
        self.rig, self.selection, self.jobs, self.notifier, self.settings = rig, selection, jobs, notifier, settings
        self.setWindowTitle("ReflectScan")
        self.resize(1280, 860)
        self.view = SceneView(rig, selection)
        self.problem_bar = ProblemBar(notifier, rig)
        self.problem_bar.buttons["reconnect"].clicked.connect(self.reconnect)
        centre = QWidget()
        cl = QVBoxLayout(centre)
        cl.setContentsMargins(0, 0, 0, 0)
        cl.addWidget(self.problem_bar)
        cl.addWidget(self.view, 1)
        self.setCentralWidget(centre)
        self.devices = DevicePanel(rig)
        self.scan = ScanPanel(rig, selection, jobs)
        self.selection_panel = SelectionPanel(selection, jobs)
        self.candidates = CandidatePanel(rig, selection)
        self.coverage = CoveragePanel(selection)
        self.log_panel = LogPanel()
        self.docks: dict[str, QDockWidget] = {}
        left, right, bottom = (Qt.DockWidgetArea.LeftDockWidgetArea, Qt.DockWidgetArea.RightDockWidgetArea,
                               Qt.DockWidgetArea.BottomDockWidgetArea)
        for name, title, w, area in (("devices", "Devices", self.devices, left), ("scan", "Scan", self.scan, left),
                                     ("selection", "Selection", self.selection_panel, left),
                                     ("candidates", "Candidate lights", self.candidates, right),
                                     ("coverage", "Coverage", self.coverage, right),
                                     ("log", "Log", self.log_panel, bottom)):
            d = QDockWidget(title, self)
            d.setObjectName(f"dock_{name}")
            d.setWidget(w if name in ("candidates", "log") else Scrolled(w))   # the others scroll when squeezed
            self.addDockWidget(area, d)
            self.docks[name] = d
        self._add_relight()
        default_layout(self)            # narrow dock columns, a short log: the 3-D view gets the room left
        fit_columns(self)               # (a saved layout overrides them)
        self._build_menus()
        self.status = self.statusBar()
        jobs.progress.connect(lambda k, stage, d, t: self.status.showMessage(f"{k}: {stage} {d}/{t}"))
        jobs.running.connect(lambda k, on: self.status.showMessage(f"{k} {'running' if on else 'ended'}", 3000))
        notifier.problem.connect(lambda p: self.status.showMessage(p.message, 10000))
        rig.session_changed.connect(self._session_changed)
        selection.thresholds_changed.connect(self._save_thresholds)
        self._restore()

    def _add_relight(self) -> None:
        """The textured / relit model in the 3-D view and its panel (a tab beside the coverage)."""
        from app.relight_controller import RelightController
        from app.relight_view import ModelLayer, RelightPanel

        self.relight = RelightController(self.jobs, self.notifier, self)
        self.model_layer = ModelLayer(self.view, self.relight, self)
        self.relight_panel = RelightPanel(self.relight)
        d = QDockWidget("Relight", self)
        d.setObjectName("dock_relight")
        d.setWidget(Scrolled(self.relight_panel))
        self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, d)
        self.tabifyDockWidget(self.docks["coverage"], d)
        self.docks["coverage"].raise_()         # the relight tab is raised when there is a model to show
        self.docks["relight"] = d
        self.rig.session_changed.connect(self.relight.set_session)
        self.rig.scan_started.connect(lambda *_: self.relight.clear())
        self.relight.model_changed.connect(lambda: d.raise_() if self.relight.mode else None)
        #: what must hold before the window counts as drawn (``--screenshot`` waits for all)
        self.ready_checks: list[Any] = [lambda: self.relight.ready and self.model_layer.up_to_date]

    def is_ready(self) -> bool:
        """Every view has drawn what was asked (see :attr:`ready_checks`) and no job runs."""
        return not self.jobs.busy() and all(check() for check in self.ready_checks)

    def save_screenshot(self, path: str | Path) -> bool:
        """Save the whole window (QWidget.grab) as a PNG, atomically; False if it could not be written.

        Qt's own save wrote in place: a full disk left half a PNG, and a FIFO of that name blocked the window.
        """
        from PySide6.QtCore import QBuffer, QByteArray, QIODevice

        from core.errors import ReflectScanError
        from core.session import atomic
        data = QByteArray()
        buffer = QBuffer(data)
        buffer.open(QIODevice.OpenModeFlag.WriteOnly)
        if not self.grab().save(buffer, "PNG"):
            return False
        try:
            atomic.refuse_special(Path(path))
            atomic.write_bytes(path, bytes(data.data()))
        except (OSError, ReflectScanError):
            return False
        return True

    def screenshot_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Save a screenshot of the window", "reflectscan.png",
                                              "PNG images (*.png)")
        if path and not self.save_screenshot(path):
            self.status.showMessage(f"{path}: could not write the screenshot", 10000)

    def export_dialog(self) -> Any:
        """Open the export dialog on the current session (None, and a status message, without one)."""
        if self.rig.session is None:
            self.status.showMessage("no session: scan or open one before exporting", 10000)
            return None
        from app.export_dialog import ExportDialog
        dlg = getattr(self, "_export", None)
        if dlg is None or dlg.session is not self.rig.session:   # one dialog per session, kept for its log
            if dlg is not None and not self.jobs.busy("export"):
                dlg.deleteLater()
            dlg = self._export = ExportDialog(self.rig.session, self.jobs, self, results=self.relight.results)
        dlg.show()
        dlg.raise_()
        return dlg

    # ------------------------------------------------------------ menus
    def _action(self, menu: QMenu, text: str, slot: Any, shortcut: Any = None) -> QAction:
        a = QAction(text, self)
        if shortcut is not None:
            a.setShortcut(QKeySequence(shortcut))
        a.triggered.connect(slot)
        menu.addAction(a)
        self.addAction(a)
        return a

    def _build_menus(self) -> None:
        m = self.menuBar().addMenu("&Session")
        self.actions: dict[str, QAction] = {}
        self.actions["new"] = self._action(m, "&New", self.new_session, QKeySequence.StandardKey.New)
        self.actions["open"] = self._action(m, "&Open...", self.open_dialog, QKeySequence.StandardKey.Open)
        self.actions["save_as"] = self._action(m, "Save &as...", self.save_as_dialog, QKeySequence.StandardKey.SaveAs)
        self.actions["export"] = self._action(m, "&Export model...", self.export_dialog, "Ctrl+Shift+X")
        self.recent_menu = m.addMenu("&Recent sessions")
        m.addSeparator()
        self._action(m, "&Quit", self.close, QKeySequence.StandardKey.Quit)
        s = self.menuBar().addMenu("S&can")
        self.actions["home"] = self._action(s, "&Home devices", self.rig.home, "Ctrl+H")
        self.actions["range"] = self._action(s, "&Range scan", lambda: self.rig.range_scan(), "Ctrl+R")
        self.actions["capture"] = self._action(s, "&Capture selected lights",
                                               lambda: self.rig.capture(self.selection.lights), "Ctrl+Shift+C")
        self.actions["resume"] = self._action(s, "Res&ume", self.rig.resume, "Ctrl+Shift+R")
        self.actions["cancel"] = self._action(s, "Cancel running job", self.jobs.cancel_all, "Esc")
        sel = self.menuBar().addMenu("Se&lection")
        self.actions["step"] = self._action(sel, "&Step", self.selection.step_once, "F10")
        self.actions["run"] = self._action(sel, "&Run", self.selection.run, "F5")
        self.actions["stop"] = self._action(sel, "S&top", self.selection.stop, "Shift+F5")
        v = self.view_menu = self.menuBar().addMenu("&View")
        self.actions["screenshot"] = self._action(v, "Save &screenshot...", self.screenshot_dialog, "F12")
        v.addSeparator()
        for d in self.docks.values():
            v.addAction(d.toggleViewAction())
        self._fill_recent()

    # --------------------------------------------------------- sessions
    def new_session(self) -> None:
        self.rig.new_session()
        self.selection.set_session(None)

    def open_session(self, folder: str | Path) -> bool:
        return self.rig.open_session(folder)

    def open_dialog(self) -> None:
        folder = QFileDialog.getExistingDirectory(self, "Open a session folder", str(self.rig.session_root))
        if folder:
            self.open_session(folder)

    def save_as_dialog(self) -> None:
        folder = QFileDialog.getExistingDirectory(self, "Save the session as (an empty folder)",
                                                  str(self.rig.session_root))
        if folder:
            self.rig.save_as(folder)

    def _session_changed(self, session: Any) -> None:
        self.selection.set_session(session)
        if session is not None:
            recent = [str(session.root)] + [r for r in self.recent() if r != str(session.root)]
            self.settings.setValue("recent", recent[:MAX_RECENT])
            self._fill_recent()
            self.setWindowTitle(f"ReflectScan - {session.root.name}")
        else:
            self.setWindowTitle("ReflectScan")

    def recent(self) -> list[str]:
        v = self.settings.value("recent", [])
        return [v] if isinstance(v, str) else list(v or [])

    def _fill_recent(self) -> None:
        self.recent_menu.clear()
        for r in self.recent():
            a = self.recent_menu.addAction(r)
            a.triggered.connect(lambda _=False, r=r: self.open_session(r))
        self.recent_menu.setEnabled(bool(self.recent()))

    # --------------------------------------------------------- devices
    def reconnect(self) -> None:
        """Reopen both devices with the specs of the device panel."""
        self.problem_bar.hide()
        self.rig.connect_scanner(self.devices.scanner_spec())
        self.rig.connect_mover(self.devices.mover_spec())

    # -------------------------------------------------------- settings
    def _save_thresholds(self, th1: float, th2: float, tr: float) -> None:
        self.settings.setValue("thresholds", [th1, th2, tr])

    def _restore(self) -> None:
        geo, state = self.settings.value("geometry"), self.settings.value("window_state")
        if geo is not None:
            self.restoreGeometry(geo)
        if state is not None:
            self.restoreState(state)
        th = self.settings.value("thresholds")
        if th:
            with contextlib.suppress(TypeError, ValueError):
                self.selection.set_thresholds(*(float(x) for x in th))
        for box, key in ((self.devices.scanner_port, "scanner_port"), (self.devices.mover_port, "mover_port")):
            port = self.settings.value(key)
            if port:
                box.setEditText(str(port))

    def confirm_close(self, kinds: list[str]) -> bool:
        """Ask whether to cancel the running ``kinds`` (of :data:`ASK_ON_CLOSE`) and close; True: close."""
        from PySide6.QtWidgets import QMessageBox
        lost = "; ".join(f"the {k} job: {ASK_ON_CLOSE[k]}" for k in kinds)
        box = QMessageBox(QMessageBox.Icon.Question, "Close ReflectScan",
                          f"Closing the window cancels {lost}.", parent=self)
        close = box.addButton("Cancel the job and close", QMessageBox.ButtonRole.AcceptRole)
        box.setDefaultButton(box.addButton("Keep it running", QMessageBox.ButtonRole.RejectRole))
        box.exec()
        return box.clickedButton() is close

    def closeEvent(self, e: QCloseEvent) -> None:
        """Ask before cancelling a scan, capture, estimation, copy or export; save the layout, stop and wait for
        every job, close the 3-D view."""
        asked = [k for k in self.jobs.kinds() if k in ASK_ON_CLOSE]
        if asked and not self.jobs.closed and not self.confirm_close(asked):
            e.ignore()                          # (it closed at once: a capture cancelled by a stray Ctrl+Q)
            return
        self.settings.setValue("geometry", self.saveGeometry())
        self.settings.setValue("window_state", self.saveState())
        for key, box in (("scanner_port", self.devices.scanner_port), ("mover_port", self.devices.mover_port)):
            self.settings.setValue(key, box.currentText())
        self.settings.sync()
        if not self.jobs.shutdown(10000):
            log.error("a job did not end within 10 s of the cancel; closing anyway")
        QApplication.processEvents()  # what the workers queued before they ended, while the view is open
        self.view.close_interactor()
        self.log_panel.detach()
        super().closeEvent(e)


def build(scanner: Scanner | None = None, mover: LightMover | None = None, *, settings: QSettings | None = None,
          session_root: str | Path | None = None, object_name: str = "duck",
          pace_s: float = 0.05) -> MainWindow:
    """A window with its controllers around the given devices (the caller owns the devices)."""
    jobs, notifier = Jobs(), Notifier()
    rig = RigController(jobs, notifier, scanner, mover, session_root=session_root, object_name=object_name)
    selection = SelectionController(jobs, notifier, pace_s=pace_s)
    selection.follow_mover(rig)         # the candidates outside the mover's travel are never chosen
    win = MainWindow(rig, selection, jobs, notifier, settings or QSettings("ReflectScan", "ReflectScan"))
    for obj in (jobs, notifier, rig, selection):
        obj.setParent(win)
    add_estimation(win)
    install_availability(win)           # last: its slots run after the panels' own (a job row's start button)
    return win
