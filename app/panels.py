"""Docked panels: devices, scanning, selection controls and the log.

Each panel takes its controller in ``__init__``, calls its methods and
follows its signals; none keeps business state.
"""

from __future__ import annotations

import contextlib
import logging
import re
from pathlib import Path

from PySide6.QtCore import QObject, Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QGridLayout,
    QHBoxLayout,
    QLabel,
    QPlainTextEdit,
    QProgressBar,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from app.devices import list_ports
from app.jobs import Jobs
from app.rig_controller import RigController
from app.selection_controller import SelectionController
from core.selection import Step
from core.textlist import names
from hardware.device_spec import DeviceSpec


class DevicePanel(QWidget):
    """Connect the scanner and the mover (simulated or serial), see their state, home, move."""

    def __init__(self, rig: RigController, parent: QWidget | None = None):
        super().__init__(parent)
        self.rig = rig
        lay = QGridLayout(self)
        self.scanner_kind = QComboBox()
        self.scanner_kind.addItems(["sim:duck", "sim:vase", "sim:sphere", "serial"])
        self.mover_kind = QComboBox()
        self.mover_kind.addItems(["sim", "serial"])
        self.scanner_port = QComboBox(editable=True)
        self.mover_port = QComboBox(editable=True)
        self.refresh_button = QPushButton("Refresh ports")
        # "Connect" on the device's row ("Connect scanner" made the left column too wide for a 1024 px window)
        self.connect_scanner_button = QPushButton("Connect")
        self.connect_scanner_button.setToolTip("connect the scanner picked on this row")
        self.connect_mover_button = QPushButton("Connect")
        self.connect_mover_button.setToolTip("connect the light mover picked on this row")
        self.home_button = QPushButton("Home")
        self.move_light = QSpinBox()
        self.move_light.setRange(0, rig.rig.n_lights - 1)
        self.move_button = QPushButton("Move light to")
        self.state = QLabel()
        self.state.setWordWrap(True)
        lay.addWidget(QLabel("scanner"), 0, 0)
        lay.addWidget(self.scanner_kind, 0, 1)
        lay.addWidget(self.scanner_port, 0, 2)
        lay.addWidget(self.connect_scanner_button, 0, 3)
        lay.addWidget(QLabel("mover"), 1, 0)
        lay.addWidget(self.mover_kind, 1, 1)
        lay.addWidget(self.mover_port, 1, 2)
        lay.addWidget(self.connect_mover_button, 1, 3)
        lay.addWidget(self.refresh_button, 2, 0, 1, 2)
        lay.addWidget(self.home_button, 2, 2, 1, 2)
        lay.addWidget(self.move_button, 3, 0, 1, 2)
        lay.addWidget(self.move_light, 3, 2, 1, 2)
        lay.addWidget(self.state, 4, 0, 1, 4)
        # Tab goes along each row (it went by creation: scanner kind, mover kind, scanner port, mover port, ...)
        chain = (self.scanner_kind, self.scanner_port, self.connect_scanner_button, self.mover_kind,
                 self.mover_port, self.connect_mover_button, self.refresh_button, self.home_button,
                 self.move_light, self.move_button)
        for a, b in zip(chain[:-1], chain[1:], strict=True):
            QWidget.setTabOrder(a, b)
        self.refresh_button.clicked.connect(self.refresh_ports)
        self.connect_scanner_button.clicked.connect(self._connect_scanner)
        self.connect_mover_button.clicked.connect(self._connect_mover)
        self.home_button.clicked.connect(rig.home)
        self.move_button.clicked.connect(lambda: rig.move_to(self.move_light.value()))
        rig.devices_changed.connect(self.show_state)
        rig.light_moved.connect(lambda _: self.show_state())
        self.refresh_ports()
        self.show_state()

    def refresh_ports(self) -> None:
        """Fill the port pickers from pyserial and the running emulators."""
        ports = list_ports()
        for box, kind in ((self.scanner_port, "scanner"), (self.mover_port, "mover")):
            current = box.currentText()
            box.clear()
            # emulators of the right kind first
            ranked = sorted(ports, key=lambda p: (kind not in p[1], p[0]))
            for port, desc in ranked:
                box.addItem(port)
                box.setItemData(box.count() - 1, desc)
            if current:
                box.setEditText(current)

    def show_specs(self, scanner: DeviceSpec, mover: DeviceSpec) -> None:
        """Set the pickers to the devices the window was opened on (``--scanner``, ``--mover``)."""
        for spec, kind, port, sim in ((scanner, self.scanner_kind, self.scanner_port, f"sim:{scanner.sim_object}"),
                                      (mover, self.mover_kind, self.mover_port, "sim")):
            text = "serial" if spec.kind == "serial" else sim
            if kind.findText(text) < 0:
                kind.addItem(text)                  # sim:OBJECT of another object or a mesh file
            kind.setCurrentText(text)
            if spec.kind == "serial":
                port.setEditText(spec.arg)

    def scanner_spec(self) -> str:
        k = self.scanner_kind.currentText()
        return f"serial:{self.scanner_port.currentText()}" if k == "serial" else k

    def mover_spec(self) -> str:
        k = self.mover_kind.currentText()
        return f"serial:{self.mover_port.currentText()}" if k == "serial" else k

    def _connect_scanner(self) -> None:
        self.rig.connect_scanner(self.scanner_spec())

    def _connect_mover(self) -> None:
        self.rig.connect_mover(self.mover_spec())

    def show_state(self) -> None:
        r = self.rig
        sc = r.scanner.name if r.scanner is not None else "not connected"
        mv = "not connected"
        if r.mover is not None:
            x, y = r.mover.position()
            homed = getattr(r.mover, "homed", None)
            mv = (f"{r.mover.name} at ({x:.1f}, {y:.1f}) mm"
                  + ("" if homed is None else (", homed" if homed else ", NOT homed"))
                  + (f", light at candidate {r.light}" if r.light is not None else ""))
        self.state.setText(f"Scanner: {sc}\nMover: {mv}")


def notice_label() -> QLabel:
    """A hidden, word-wrapped label for a notice (amber: not an error)."""
    label = QLabel()
    label.setWordWrap(True)
    label.setStyleSheet("color: #b07000;")
    label.hide()
    return label


def say(label: QLabel, text: str) -> None:
    """Show ``text`` in a :func:`notice_label` (hidden when empty)."""
    label.setText(text)
    label.setVisible(bool(text))


def saved_line(saved: dict | None) -> str:
    """What a session's ``selection.json`` chose: ``saved selection: 3 light(s) 7, 2, 40: diffuse 99.1 %, ...``."""
    if not saved:
        return ""
    lights = [int(x) for x in saved["lights"]]
    head = f"saved selection: {len(lights)} light(s) {names(lights)}"
    with contextlib.suppress(TypeError, ValueError, AttributeError, KeyError, IndexError):   # ratios unreadable
        last = saved["steps"][-1]
        return f"{head}: diffuse {100 * float(last['diffuse_ratio']):.1f} %, " \
               f"specular {100 * float(last['specular_ratio']):.1f} %"
    return head


class JobRow(QWidget):
    """A start button, a progress bar and a cancel button for one job kind."""

    def __init__(self, jobs: Jobs, kinds: tuple[str, ...], label: str, parent: QWidget | None = None):
        super().__init__(parent)
        self.kinds, self.jobs = kinds, jobs
        lay = QHBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        self.start = QPushButton(label)
        self.bar = QProgressBar()
        self.bar.setRange(0, 100)
        self.bar.setFormat("%p %")
        self.cancel = QPushButton("Cancel")
        self.cancel.setEnabled(False)
        lay.addWidget(self.start)
        lay.addWidget(self.bar, 1)
        lay.addWidget(self.cancel)
        self.cancel.clicked.connect(lambda: [jobs.cancel(k) for k in kinds])
        jobs.progress.connect(self._progress)
        jobs.running.connect(self._running)

    def _progress(self, kind: str, stage: str, done: int, total: int) -> None:
        if kind in self.kinds:
            self.bar.setValue(int(100 * done / total) if total > 0 else 100)
            self.bar.setFormat(f"{stage}: %p %")

    def _running(self, kind: str, on: bool) -> None:
        """A job starts from an empty bar; one cancelled or failed says so (its bar had stayed at the stage and
        share it reached, as if it were still running)."""
        if kind in self.kinds:
            self.cancel.setEnabled(on)
            self.start.setEnabled(not on)
            if on:
                self.bar.setValue(0)
                self.bar.setFormat("starting")
            elif self.jobs.outcome.get(kind) in ("cancelled", "failed"):
                self.bar.setFormat(f"{self.jobs.outcome[kind]} at {self.bar.format()}")


class ScanPanel(QWidget):
    """Range revolution and capture of the selected lights, each with progress and cancel; resume."""

    def __init__(self, rig: RigController, selection: SelectionController, jobs: Jobs,
                 parent: QWidget | None = None):
        super().__init__(parent)
        self.rig = rig
        self.selection = selection
        lay = QVBoxLayout(self)
        self.range_row = JobRow(jobs, ("range",), "Range scan")
        self.capture_row = JobRow(jobs, ("capture",), "Capture selected")
        self.resume_button = QPushButton("Resume")
        self.resume_button.setEnabled(False)
        self.session_label = QLabel("no session")
        self.session_label.setWordWrap(True)   # two lines from the start, as a session shows: the dock keeps its fit
        self.session_label.setMinimumHeight(2 * self.session_label.fontMetrics().lineSpacing())
        lay.addWidget(self.range_row)
        lay.addWidget(self.capture_row)
        lay.addWidget(self.resume_button)
        lay.addWidget(self.session_label)
        self.range_row.start.clicked.connect(lambda: rig.range_scan())
        self.capture_row.start.clicked.connect(lambda: rig.capture(selection.lights))
        self.resume_button.clicked.connect(rig.resume)
        rig.resumable.connect(lambda kind: self.resume_button.setEnabled(bool(kind)))
        rig.session_changed.connect(self.show_session)

    def show_session(self, s: object) -> None:
        """The session's folder (``~`` for the home folder) and size, and its textures."""
        if s is None:
            self.session_label.setText("no session (the next range scan starts one)")
            return
        root, home = Path(s.root), Path.home()
        shown = f"~/{root.relative_to(home)}" if root.is_relative_to(home) and root != home else str(root)
        lights = f"textures of lights {names(s.lights)}" if s.lights else "no texture captured yet"
        self.session_label.setText(f"{shown}\n{s.width} x {s.height}, {lights}")
        self.session_label.setToolTip(str(root))


class SelectionPanel(QWidget):
    """Thresholds (immediate re-run) and step / run / stop of the live selection."""

    def __init__(self, selection: SelectionController, jobs: Jobs, parent: QWidget | None = None):
        super().__init__(parent)
        self.selection = selection
        lay = QFormLayout(self)
        self.th1 = QDoubleSpinBox(decimals=1, minimum=0.5, maximum=89.5, singleStep=1.0, suffix=" deg")
        self.th2 = QDoubleSpinBox(decimals=1, minimum=0.5, maximum=89.5, singleStep=1.0, suffix=" deg")
        self.tr = QDoubleSpinBox(decimals=3, minimum=0.05, maximum=1.0, singleStep=0.01)
        self.th1.setValue(selection.th1)
        self.th2.setValue(selection.th2)
        self.tr.setValue(selection.tr)
        # 1 shows as "auto": the window chosen from the scan's range noise
        self.window = QSpinBox(minimum=1, maximum=15, singleStep=2, suffix=" px")
        self.window.setSpecialValueText("auto")
        self.window.setValue(1 if selection.normal_window == "auto" else int(selection.normal_window))
        self.window.setToolTip("Window of the quadratic normal fit (odd). auto: 5 unless the range scan is noisy, "
                               "then larger. The estimation uses the same window.")
        self.prune = QCheckBox("drop lights not needed at the end")
        self.prune.setChecked(selection.prune)
        self.prune.setToolTip("After the stopping rule is met, drop the early picks that later ones made "
                              "redundant (the diffuse coverage stays whole). Fewer revolutions to capture.")
        row = QHBoxLayout()
        self.step_button = QPushButton("Step")
        self.run_button = QPushButton("Run")
        self.stop_button = QPushButton("Stop")
        for b in (self.step_button, self.run_button, self.stop_button):
            row.addWidget(b)
        self.bar = QProgressBar()
        self.result = QLabel("")
        self.result.setWordWrap(True)      # room for 3 lines from the start: the panel's height stays as laid out
        self.result.setMinimumHeight(3 * self.result.fontMetrics().lineSpacing())
        lay.addRow("diffuse-only above (th1)", self.th1)
        lay.addRow("strong specular below (th2)", self.th2)
        lay.addRow("stop at share (tr)", self.tr)
        lay.addRow("normal window", self.window)
        lay.addRow(self.prune)
        lay.addRow(row)
        lay.addRow(self.bar)
        lay.addRow(self.result)
        for box in (self.th1, self.th2, self.tr):
            box.editingFinished.connect(self.apply_thresholds)
        self.prune.toggled.connect(selection.set_prune)
        self.window.editingFinished.connect(self.apply_window)
        self.step_button.clicked.connect(selection.step_once)
        self.run_button.clicked.connect(selection.run)
        self.stop_button.clicked.connect(selection.stop)
        selection.step.connect(self._show_step)
        selection.steps_replaced.connect(self._replaced)
        selection.thresholds_changed.connect(self._show_thresholds)
        jobs.progress.connect(lambda kind, stage, d, t: self._progress(kind, stage, d, t))

    def _replaced(self, steps: list[Step]) -> None:
        """The kept lights, or none: another session (its result line and bar start over)."""
        if steps:
            self._show_step(steps[-1])
        else:
            self.result.setText(saved_line(self.selection.saved))     # a reopened session's selection, or none
            self.bar.reset()

    def _show_step(self, s: Step) -> None:
        self.result.setText(f"{s.number} light(s) {names(self.selection.lights)}: "
                            f"diffuse {100 * s.diffuse_ratio:.1f} %, specular {100 * s.specular_ratio:.1f} %")

    def apply_window(self) -> None:
        w = self.window.value()
        if w % 2 == 0:                       # typed an even number: the next odd one
            w += 1
            self.window.setValue(w)
        if not self.selection.set_normal_window("auto" if w == 1 else w):
            current = self.selection.normal_window
            self.window.setValue(1 if current == "auto" else int(current))

    def apply_thresholds(self) -> None:
        self.selection.set_thresholds(self.th1.value(), self.th2.value(), self.tr.value())

    def _show_thresholds(self, th1: float, th2: float, tr: float) -> None:
        for box, v in ((self.th1, th1), (self.th2, th2), (self.tr, tr)):
            box.blockSignals(True)
            box.setValue(v)
            box.blockSignals(False)

    def _progress(self, kind: str, stage: str, done: int, total: int) -> None:
        if kind == "predict":
            self.bar.setValue(int(100 * done / total) if total > 0 else 100)
            self.bar.setFormat(f"{stage}: %p %")


def home_as_tilde(text: str) -> str:
    """``text`` with each path under the home folder written ``~/...``, as the scan panel names the session."""
    home = str(Path.home()).rstrip("/")
    return re.sub(rf"(?<![\w/.~-]){re.escape(home)}(?=/)", "~", text) if home else text


class _Records(QObject):
    record = Signal(str)


class _LogBridge(logging.Handler):
    """A logging handler passing each record on as a Qt signal (queued to the GUI thread)."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.signals = _Records()
        self.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s", "%H:%M:%S"))

    def emit(self, record: logging.LogRecord) -> None:
        with contextlib.suppress(RuntimeError):  # the panel is gone
            self.signals.record.emit(self.format(record))


class LogPanel(QPlainTextEdit):
    """The application log (logger ``reflectscan``), newest line last; paths under the home folder as ``~/...``."""

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.setReadOnly(True)
        self.setMaximumBlockCount(5000)
        self.bridge = _LogBridge()
        self.bridge.signals.record.connect(lambda line: self.appendPlainText(home_as_tilde(line)))
        self.logger = logging.getLogger("reflectscan")
        self.logger.addHandler(self.bridge)
        if self.logger.level == logging.NOTSET or self.logger.level > logging.INFO:
            self.logger.setLevel(logging.INFO)

    def detach(self) -> None:
        """Stop receiving log records (call when the window closes)."""
        self.logger.removeHandler(self.bridge)
