"""The export dialog: every format of ``reflectscan export`` (and the maps alone), with progress.

The export runs as ``core.export.export_job`` in a worker (``export`` job,
:class:`app.jobs.Jobs`); *Open folder* shows the output folder in the
desktop's file manager afterwards (``QDesktopServices.openUrl``).  The chosen
maps' recorded inputs are checked in a worker too (``export_check``): stale maps
are said above the progress, maps of other geometry are said and not exported.
"""

from __future__ import annotations

from collections.abc import Generator
from pathlib import Path
from typing import Any

from PySide6.QtCore import QSignalBlocker, QUrl
from PySide6.QtGui import QDesktopServices, QShowEvent
from PySide6.QtWidgets import (
    QComboBox,
    QDialog,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QMessageBox,
    QPlainTextEdit,
    QProgressBar,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from app.gone import gone
from app.jobs import Jobs
from app.notify import describe
from app.panels import notice_label, say
from core.errors import Cancelled, InvalidInput
from core.export import FORMATS, export_files, export_job, export_target, file_stem
from core.progress import Progress
from core.session.provenance import InputsCheck, check_inputs

#: labels of the formats, in the dialog's order
LABELS = {"obj": "OBJ + MTL (textures, EXR/TIFF maps)", "ply": "PLY (per-vertex maps)",
          "glb": "glTF binary (.glb)", "maps": "Maps only (EXR, TIFF, PNG)"}


def inputs_job(session: Any, results: str) -> Generator[Progress, None, InputsCheck]:
    """Job: how the ``results`` maps' recorded inputs compare with the session's files now (hashes them)."""
    yield Progress("checking the maps' inputs", 0, 1)
    return check_inputs(session, results)


class ExportDialog(QDialog):
    """Export the current session's model.

    Attributes
    ----------
    files : what the last export wrote (empty before one succeeded).
    check : the chosen maps' last inputs check (None until it ends, or when it failed).
    open_url : how *Open folder* opens a folder (``QDesktopServices.openUrl``; replaceable in tests).
    confirm_replace : asked with the files an export would write over (a list of paths); they are
        replaced only when it returns True (a Yes/No question; replaceable in tests).
    """

    def __init__(self, session: Any, jobs: Jobs, parent: QWidget | None = None, *, results: str | None = None):
        super().__init__(parent)
        self.setWindowTitle("Export the model")
        self.session, self.jobs = session, jobs
        self.files: list[Path] = []
        self.check: InputsCheck | None = None
        self._recheck = False
        self._shown = False
        self.open_url = QDesktopServices.openUrl
        self.confirm_replace = self._ask_replace
        lay = QVBoxLayout(self)
        lay.addLayout(self._form(results))
        self.hint = QLabel()
        self.hint.setWordWrap(True)
        lay.addWidget(self.hint)
        self.notice = notice_label()        # stale maps or other geometry (the inputs check); hidden when current
        lay.addWidget(self.notice)
        self.progress = QProgressBar()
        self.progress.setRange(0, 2)
        self.progress.setValue(0)
        lay.addWidget(self.progress)
        self.log = QPlainTextEdit()
        self.log.setReadOnly(True)
        self.log.setMaximumHeight(120)
        lay.addWidget(self.log)
        lay.addLayout(self._buttons())
        self.export_button.clicked.connect(self.export)
        self.cancel_button.clicked.connect(lambda: self.jobs.cancel("export"))
        self.open_button.clicked.connect(self.open_folder)
        self.close_button.clicked.connect(self.close)
        self.format.currentIndexChanged.connect(self._hint)
        self.results.currentIndexChanged.connect(self.check_maps)
        jobs.progress.connect(self._progress)
        jobs.running.connect(self._job_running)
        self._enable()
        self._hint()
        if self.results.count() == 0:
            self.hint.setText("This session has no parameter maps yet: run the estimation first.")
        else:
            self.check_maps()

    def _form(self, results: str | None) -> QFormLayout:
        """Format, results folder (``results`` if the session has it, else the one named ``results``), output
        folder and name."""
        form = QFormLayout()
        self.format = QComboBox()
        for key in FORMATS:
            self.format.addItem(LABELS[key], key)
        self.results = QComboBox()
        for f in self.session.result_folders():
            self.results.addItem(f, f)
        if results is not None and self.results.findData(results) >= 0:
            self.results.setCurrentIndex(self.results.findData(results))
        elif self.results.findData("results") >= 0:
            self.results.setCurrentIndex(self.results.findData("results"))
        self.folder = QLineEdit(str(Path(self.session.root) / "export"))
        browse = QPushButton("Browse...")
        browse.clicked.connect(self._browse)
        row = QHBoxLayout()
        row.addWidget(self.folder, 1)
        row.addWidget(browse)
        obj = self.session.manifest.get("object")
        self.name = QLineEdit(file_stem(obj))       # one line, no path separator: a name the export takes
        form.addRow("Format", self.format)
        form.addRow("Maps", self.results)
        form.addRow("Folder", row)
        form.addRow("Name", self.name)
        return form

    def _buttons(self) -> QHBoxLayout:
        buttons = QHBoxLayout()
        self.export_button = QPushButton("Export")
        self.cancel_button = QPushButton("Cancel")
        self.open_button = QPushButton("Open folder")
        self.close_button = QPushButton("Close")
        self.open_button.setEnabled(False)
        self.cancel_button.setEnabled(False)
        for b in (self.export_button, self.cancel_button, self.open_button, self.close_button):
            buttons.addWidget(b)
        return buttons

    def showEvent(self, e: QShowEvent) -> None:
        """Shown again (the window keeps one dialog per session): :meth:`refresh` first."""
        if self._shown:
            self.refresh()
        self._shown = True
        super().showEvent(e)

    def refresh(self) -> None:
        """Read the session's results folders again, keeping the one chosen, and check the maps again.

        A dialog opened before an estimation kept 'no parameter maps yet' and a disabled *Export* when it was
        opened again after the estimation had written them; the folder, name and format typed stay.
        """
        current = self.results.currentData()
        with QSignalBlocker(self.results):
            self.results.clear()
            for f in self.session.result_folders():
                self.results.addItem(f, f)
            for want in (current, "results"):
                if want is not None and self.results.findData(want) >= 0:
                    self.results.setCurrentIndex(self.results.findData(want))
                    break
        if self.results.count() == 0:
            self.export_button.setEnabled(False)
            self.hint.setText("This session has no parameter maps yet: run the estimation first.")
        elif not self.jobs.busy("export"):
            self._hint()
            self.check_maps()

    def set_format(self, fmt: str) -> None:
        self.format.setCurrentIndex(self.format.findData(fmt))

    def _hint(self, *_: Any) -> None:
        fmt = self.format.currentData()
        self.hint.setText(f"{FORMATS[fmt][1]}.")

    def check_maps(self, *_: Any) -> None:
        """Check the chosen maps' recorded inputs in a worker; again when the choice changed meanwhile."""
        self.check = None
        self.notice.hide()
        if self.jobs.busy("export_check"):
            self._recheck = True
            return
        self._recheck = False
        self.jobs.start("export_check", inputs_job, self.session, self.results.currentData(),
                        on_result=self._checked, on_error=self._check_failed, on_end=self._check_ended)

    def _checked(self, check: InputsCheck) -> None:
        if self._recheck:                    # of a choice no longer shown
            return
        self.check = check
        say(self.notice, check.message() if check.other_geometry or check.stale else "")

    def _check_failed(self, exc: BaseException) -> None:
        if not self._recheck and not isinstance(exc, Cancelled):
            say(self.notice, describe(exc).message)

    def _check_ended(self) -> None:
        if self._recheck:
            self.check_maps()
        elif not self.jobs.busy("export"):
            self._enable()

    def _browse(self) -> None:
        folder = QFileDialog.getExistingDirectory(self, "Export into the folder", self.folder.text())
        if folder:
            self.folder.setText(folder)

    def target(self) -> Path:
        """The file (for ``maps`` the stem) the current settings write.

        A relative folder is inside the session folder, never the process's working folder (an
        empty field exported there, into wherever the window was started from).

        Raises
        ------
        InvalidInput for an empty folder or a bad name.
        """
        text = self.folder.text().strip()
        if not text:
            raise InvalidInput("no output folder: type one or pick it with Browse...")
        folder = Path(text).expanduser()
        if not folder.is_absolute():
            folder = Path(self.session.root) / folder
        return export_target(folder, self.name.text(), self.format.currentData())

    def export(self) -> None:
        """Start the export in a worker (one message in the log if the settings are bad)."""
        if self.jobs.busy("export"):
            return
        if self.jobs.busy("estimate"):
            self.log.appendPlainText("error: an estimation is running and replaces a results folder as it ends: "
                                     "export once it has (or cancel it)")
            return
        if (problem := gone(self.session, "nothing is exported")) is not None:
            self.log.appendPlainText(f"error: {problem}")   # it said '<session>: No such file or directory'
            return
        try:
            target = self.target()
        except InvalidInput as e:  # a bad name: say so, keep the dialog open
            self.log.appendPlainText(f"error: {e}")
            return
        existing = [f for f in export_files(target, self.format.currentData()) if f.exists()]
        if existing and not self.confirm_replace(existing):
            more = ", ..." if len(existing) > 3 else ""
            self.log.appendPlainText(f"not exported: {len(existing)} file(s) would be replaced "
                                     f"({', '.join(f.name for f in existing[:3])}{more})")
            return
        self.files = []
        self.open_button.setEnabled(False)
        self.export_button.setEnabled(False)
        self.cancel_button.setEnabled(True)
        self.progress.setValue(0)
        self.log.appendPlainText(f"exporting {self.format.currentData()} to {target} ...")
        started = self.jobs.start("export", export_job, self.session, self.format.currentData(), target,
                                  self.results.currentData(), on_result=self._done, on_error=self._failed,
                                  on_end=self._ended)
        if started is None:
            self._ended()

    def _ask_replace(self, files: list[Path]) -> bool:
        names = "\n".join(f.name for f in files[:8]) + ("\n..." if len(files) > 8 else "")
        answer = QMessageBox.question(self, "Replace files?",
                                      f"{len(files)} file(s) in {files[0].parent} would be replaced:\n{names}",
                                      QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No,
                                      QMessageBox.StandardButton.No)
        return answer == QMessageBox.StandardButton.Yes

    def _progress(self, kind: str, stage: str, done: int, total: int) -> None:
        if kind == "export":
            self.progress.setRange(0, max(total, 1))
            self.progress.setValue(done)
            self.progress.setFormat(f"{stage} %p%")

    def _done(self, files: list[Path]) -> None:
        self.files = [Path(f) for f in files]
        self.log.appendPlainText(f"wrote {len(self.files)} file(s): " + ", ".join(f.name for f in self.files))
        self.open_button.setEnabled(True)

    def _failed(self, exc: BaseException) -> None:
        self.log.appendPlainText("cancelled" if isinstance(exc, Cancelled) else f"error: {describe(exc).message}")

    def _ended(self) -> None:
        self._enable()
        self.cancel_button.setEnabled(False)

    def _enable(self) -> None:
        """*Export* can run: maps to export, not of other geometry, and no estimation replacing a results folder
        (it publishes its folder with a rename as it ends: an export reading meanwhile could mix old and new maps)."""
        estimating = self.jobs.busy("estimate")
        self.export_button.setEnabled(self.results.count() > 0 and not (self.check and self.check.other_geometry)
                                      and not estimating)
        self.export_button.setToolTip("waits for the estimate job to end (or cancel it): it replaces a results "
                                      "folder as it ends" if estimating else "")

    def _job_running(self, kind: str, on: bool) -> None:
        if kind == "estimate" and not self.jobs.busy("export"):
            self._enable()

    def output_folder(self) -> Path:
        return self.files[0].parent if self.files else Path(self.folder.text())

    def open_folder(self) -> None:
        """Show the output folder in the desktop's file manager."""
        self.open_url(QUrl.fromLocalFile(str(self.output_folder())))
