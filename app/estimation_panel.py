"""The Estimation panel: the options of ``reflectscan estimate``, Run / Cancel with per-stage progress.

It reads its widgets into the job's settings and calls the
:class:`app.estimation_controller.EstimationController`; it keeps no state.
Below: which results folder the maps view shows (and a notice when its maps are
stale), *Residuals* (re-render the captures from the maps) and the difference of
two folders' albedo (Fig. 11).
"""

from __future__ import annotations

import contextlib
import json
from typing import Any

from PySide6.QtCore import QSettings
from PySide6.QtWidgets import (
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QSpinBox,
    QWidget,
)

from app.estimation_controller import EstimationController
from app.jobs import Jobs
from app.panels import JobRow, notice_label, say
from core.estimation import COMBINES, DEFAULT_METHOD, MAX_SPECULAR_PASSES, METHODS
from core.selection import TH1_DEG, TH2_DEG

#: the panel's number boxes, by attribute name (kept between starts of the window with the method and names)
SPINS = ("th1", "th2", "fit_below", "normal_window", "specular_passes")
#: the estimation's stages, in order, as its progress names them
STAGES = ("classification", "form factors", "diffuse", "interreflection shift", "specular residuals", "specular fit",
          "interpolation", "writing")


class EstimationPanel(QWidget):
    """Method, thresholds, windows and results name; Run / Cancel; residuals and difference maps."""

    def __init__(self, controller: EstimationController, jobs: Jobs, parent: QWidget | None = None, *,
                 store: QSettings | None = None):
        super().__init__(parent)
        self.controller, self.store = controller, store
        lay = QFormLayout(self)
        self._settings_rows(lay)
        self.row = JobRow(jobs, ("estimate",), "Estimate")
        lay.addRow(self.row)
        self.shown = QComboBox()
        self.residuals_row = JobRow(jobs, ("residuals",), "Residuals")
        self.residuals_row.start.setToolTip("re-render every captured texture from the shown maps (with "
                                            "interreflections) and show captured - predicted")
        diff = QHBoxLayout()
        self.diff_a, self.diff_b = QComboBox(), QComboBox()
        self.diff_button = QPushButton("|A - B|")
        self.diff_button.setToolTip("albedo difference of two results folders, summed over RGB (Fig. 11)")
        # across the panel, its label inside: in the field column it made the panel 451 px wide, cut in its dock
        for w in (QLabel("difference"), self.diff_a, QLabel("-"), self.diff_b, self.diff_button):
            diff.addWidget(w)
        lay.addRow("show folder", self.shown)
        self.notice = notice_label()      # the shown maps are stale (the controller's notice); hidden when none
        lay.addRow(self.notice)
        lay.addRow(self.residuals_row)
        lay.addRow(diff)
        self.row.start.clicked.connect(self.run)
        self.residuals_row.start.clicked.connect(controller.compute_residuals)
        self.shown.activated.connect(lambda _: controller.show_folder(self.shown.currentText()))
        self.diff_button.clicked.connect(lambda: controller.show_difference(self.diff_a.currentText(),
                                                                            self.diff_b.currentText()))
        controller.folders_changed.connect(self.show_folders)
        controller.notice_changed.connect(self.show_notice)
        jobs.progress.connect(self._progress)

    def _settings_rows(self, lay: QFormLayout) -> None:
        """The estimation's settings, one row each: method, results folder, thresholds, windows, passes."""
        self.method = QComboBox()
        self.method.addItems(list(METHODS))
        self.method.setCurrentText(DEFAULT_METHOD)
        self.method.setToolTip("refined (default): interreflections removed, iterated to a fixed point; "
                               "radiosity: the paper's form (over-corrects in folds); conventional: no "
                               "interreflections")
        self.results = QLineEdit("results")
        self.results.setToolTip("results folder inside the session (replaced only by a complete run)")
        self.combine = QComboBox()
        self.combine.addItems(list(COMBINES))
        self.th1 = QDoubleSpinBox(decimals=1, minimum=0.5, maximum=89.5, singleStep=1.0, suffix=" deg")
        self.th2 = QDoubleSpinBox(decimals=1, minimum=0.5, maximum=89.5, singleStep=1.0, suffix=" deg")
        self.th1.setValue(TH1_DEG)
        self.th2.setValue(TH2_DEG)
        # the lowest value shows as "th1": the default of --fit-below
        self.fit_below = QDoubleSpinBox(decimals=1, minimum=0.0, maximum=89.5, singleStep=1.0, suffix=" deg")
        self.fit_below.setSpecialValueText("th1")
        self.fit_below.setToolTip("a pixel seen strongly specular twice is fitted with its observations below "
                                  "this angle (th1 by default; th2 gives the paper's fit)")
        # 1 shows as "selection's": the window the light selection used (else 5)
        self.normal_window = QSpinBox(minimum=1, maximum=15, singleStep=2, suffix=" px")
        self.normal_window.setSpecialValueText("selection's")
        self.specular_passes = QSpinBox(minimum=0, maximum=MAX_SPECULAR_PASSES, value=1)
        self.specular_passes.setToolTip("times the fitted lobes are removed from the diffuse-only observations and "
                                        "the estimate runs again (0: the paper; each about a quarter more time; 2 "
                                        "for broad lobes)")
        lay.addRow("method", self.method)
        lay.addRow("results folder", self.results)
        lay.addRow("diffuse observation", self.combine)
        lay.addRow("diffuse-only above (th1)", self.th1)
        lay.addRow("strong specular below (th2)", self.th2)
        lay.addRow("specular fit below", self.fit_below)
        lay.addRow("normal window", self.normal_window)
        lay.addRow("specular passes", self.specular_passes)

    def settings(self) -> dict[str, Any]:
        """The job's keyword settings, as ``reflectscan estimate`` passes its options."""
        fb = self.fit_below.value()
        w = self.normal_window.value()
        return {"th1_deg": self.th1.value(), "th2_deg": self.th2.value(), "combine": self.combine.currentText(),
                "fit_below_deg": None if fb == self.fit_below.minimum() else fb,
                "normal_window": None if w == 1 else w, "specular_passes": self.specular_passes.value()}

    def run(self) -> None:
        """Estimate with the panel's settings; they are kept (``store``) for the next start of the window."""
        if self.store is not None:
            self.store.setValue("estimation", json.dumps(self.saved()))
        self.controller.run(self.method.currentText(), self.results.text().strip(), **self.settings())

    def saved(self) -> dict[str, Any]:
        """The widgets' values, by name (what :meth:`restore` takes); not the results folder's name, which
        belongs to one session (a trial's name kept would send the next session's estimate there)."""
        return {"method": self.method.currentText(), "combine": self.combine.currentText(),
                **{k: getattr(self, k).value() for k in SPINS}}

    def restore(self, text: Any) -> None:
        """Set the widgets from a :meth:`saved` JSON text (the settings of the last run; they had started at the
        defaults at every start of the window); what is not there or not valid is left as it is."""
        with contextlib.suppress(TypeError, ValueError, AttributeError):
            d = json.loads(str(text))
            for key in ("method", "combine"):
                box = getattr(self, key)
                if box.findText(str(d.get(key))) >= 0:
                    box.setCurrentText(str(d[key]))
            for key in SPINS:
                if isinstance(d.get(key), (int, float)):
                    getattr(self, key).setValue(d[key])

    def show_folders(self, folders: list[str]) -> None:
        for box in (self.shown, self.diff_a, self.diff_b):
            current = box.currentText()
            box.clear()
            box.addItems(folders)
            if current in folders:
                box.setCurrentText(current)
        if self.controller.results in folders:
            self.shown.setCurrentText(self.controller.results)
        if len(folders) > 1 and self.diff_a.currentText() == self.diff_b.currentText():
            self.diff_b.setCurrentIndex(1 if self.diff_a.currentIndex() == 0 else 0)

    def show_notice(self, notice: str) -> None:
        say(self.notice, notice)

    def _progress(self, kind: str, stage: str, done: int, total: int) -> None:
        # in the bar, not in a label: a label whose text changes size re-lays the window out,
        # and every layout change renders the 3-D view again (the event loop stalled for 0.8 s)
        if kind == "estimate" and stage in STAGES:
            self.row.bar.setFormat(f"{STAGES.index(stage) + 1}/{len(STAGES)} {stage}: %p %")
