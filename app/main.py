"""The main window, and ``main()`` that opens it on the simulated rig.

The window receives its controllers (and through them its devices): nothing
is global.  Layout: the 3-D view in the centre; docks for devices, scan,
selection, candidates, coverage and log; a problem bar above the view that
shows the notifier's message with the actions it offers (reconnect, re-home,
resume).
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

from PySide6.QtCore import QSettings, Qt
from PySide6.QtGui import QAction, QCloseEvent, QKeySequence
from PySide6.QtWidgets import (
    QApplication,
    QDockWidget,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QMainWindow,
    QMenu,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from app.candidates import CandidatePanel
from app.coverage import CoveragePanel
from app.estimation_ui import add_estimation
from app.jobs import Jobs
from app.notify import ExceptHook, Notifier, Problem
from app.panels import DevicePanel, LogPanel, ScanPanel, SelectionPanel
from app.rig_controller import RigController
from app.selection_controller import SelectionController
from app.view3d import SceneView

log = logging.getLogger("reflectscan.app")
MAX_RECENT = 8
#: default widths of the left and right dock columns and height of the log, px; the docks' own minimum
#: widths (about 390 px each) bind first, so a 1280 px wide window leaves the 3-D view about 490 px
LEFT_RIGHT_WIDTH = (330, 350)
LOG_HEIGHT = 120


class ProblemBar(QWidget):
    """One message and its next steps, above the 3-D view; hidden when there is nothing to say."""

    def __init__(self, notifier: Notifier, rig: RigController, parent: QWidget | None = None):
        super().__init__(parent)
        self.rig = rig
        lay = QHBoxLayout(self)
        self.text = QLabel()
        self.text.setWordWrap(True)
        self.text.setStyleSheet("color: #ffd0d0;")
        self.setStyleSheet("background: #5a1e1e;")
        lay.addWidget(self.text, 1)
        self.buttons = {"reconnect": QPushButton("Reconnect"), "home": QPushButton("Re-home"),
                        "resume": QPushButton("Resume")}
        for b in self.buttons.values():
            lay.addWidget(b)
        self.dismiss = QPushButton("Dismiss")
        lay.addWidget(self.dismiss)
        self.buttons["home"].clicked.connect(lambda: (self.hide(), rig.home()))
        self.buttons["resume"].clicked.connect(lambda: (self.hide(), rig.resume()))
        self.dismiss.clicked.connect(self.hide)
        notifier.problem.connect(self.show_problem)
        self.problem: Problem | None = None
        self.hide()

    def show_problem(self, p: Problem) -> None:
        self.problem = p
        self.text.setText(p.message)
        for name, b in self.buttons.items():
            b.setVisible(name in p.actions)
        self.show()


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
            d.setWidget(w)
            self.addDockWidget(area, d)
            self.docks[name] = d
        self._default_layout()
        self._build_menus()
        self.status = self.statusBar()
        jobs.progress.connect(lambda k, stage, d, t: self.status.showMessage(f"{k}: {stage} {d}/{t}"))
        jobs.running.connect(lambda k, on: self.status.showMessage(f"{k} {'running' if on else 'ended'}", 3000))
        notifier.problem.connect(lambda p: self.status.showMessage(p.message, 10000))
        rig.session_changed.connect(self._session_changed)
        selection.thresholds_changed.connect(self._save_thresholds)
        self._restore()

    def _default_layout(self) -> None:
        """Narrow dock columns and a short log, so the 3-D view gets the room left (a saved layout overrides them)."""
        d = self.docks
        self.resizeDocks([d["devices"], d["candidates"]], list(LEFT_RIGHT_WIDTH), Qt.Orientation.Horizontal)
        self.resizeDocks([d["log"]], [LOG_HEIGHT], Qt.Orientation.Vertical)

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
            try:
                self.selection.set_thresholds(*(float(x) for x in th))
            except (TypeError, ValueError):
                pass
        for box, key in ((self.devices.scanner_port, "scanner_port"), (self.devices.mover_port, "mover_port")):
            port = self.settings.value(key)
            if port:
                box.setEditText(str(port))

    def closeEvent(self, e: QCloseEvent) -> None:
        """Save the layout, stop and wait for every job, close the 3-D view."""
        self.settings.setValue("geometry", self.saveGeometry())
        self.settings.setValue("window_state", self.saveState())
        self.settings.setValue("scanner_port", self.devices.scanner_port.currentText())
        self.settings.setValue("mover_port", self.devices.mover_port.currentText())
        self.settings.sync()
        if not self.jobs.shutdown(10000):
            log.error("a job did not end within 10 s of the cancel; closing anyway")
        QApplication.processEvents()  # what the workers queued before they ended, while the view is open
        self.view.close_interactor()
        self.log_panel.detach()
        super().closeEvent(e)


def build(scanner: Any = None, mover: Any = None, *, settings: QSettings | None = None,
          session_root: str | Path | None = None, object_name: str = "duck",
          pace_s: float = 0.05) -> MainWindow:
    """A window with its controllers around the given devices (the caller owns the devices)."""
    jobs = Jobs()
    notifier = Notifier()
    rig = RigController(jobs, notifier, scanner, mover, session_root=session_root, object_name=object_name)
    selection = SelectionController(jobs, notifier, pace_s=pace_s)
    win = MainWindow(rig, selection, jobs, notifier, settings or QSettings("ReflectScan", "ReflectScan"))
    for obj in (jobs, notifier, rig, selection):
        obj.setParent(win)
    add_estimation(win)
    return win


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m app", description="the ReflectScan window")
    p.add_argument("--scanner", default="sim:duck", help="sim[:OBJECT] or serial:PORT (default sim:duck)")
    p.add_argument("--mover", default="sim", help="sim or serial:PORT (default sim)")
    p.add_argument("--session", default=None, metavar="DIR", help="open this session folder")
    p.add_argument("--size", default="128x64", metavar="WxH", help="simulated scanner image size")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Open the window on the given devices (default: the simulated rig looking at the duck)."""
    from app.devices import open_scanner, parse_spec

    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    app = QApplication.instance() or QApplication(sys.argv[:1])
    w, h = (int(v) for v in args.size.lower().split("x"))
    sspec, mspec = parse_spec(args.scanner, "--scanner"), parse_spec(args.mover, "--mover")
    scanner = open_scanner(sspec, size=(w, h))
    win = build(scanner, None, object_name=sspec.arg or "duck")
    win.rig.connect_mover(mspec)
    hook = ExceptHook(win.notifier).install()
    if args.session:
        win.open_session(args.session)
    win.show()
    try:
        return app.exec()
    finally:
        hook.uninstall()
        win.rig.close_devices()
