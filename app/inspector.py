"""The pixel inspector: every map's value at the cursor, how each light saw the pixel, and its fit.

Shows what :meth:`app.estimation_controller.EstimationController.pixel`
(:mod:`core.estimation.inspect`) and ``values_at`` return for the pixel under
the maps view's cursor (a click pins a pixel, a second click follows the
cursor again): a table of map values, a table of the lights (diffuse only,
strong specular, none, shadowed, with theta and the captured value) and a
plot of the reduced observations ``z`` against theta with the fitted
Torrance-Sparrow curve and the thresholds th2 and th1.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtGui import QColor
from PySide6.QtWidgets import QLabel, QSizePolicy, QSplitter, QTableWidget, QTableWidgetItem, QVBoxLayout, QWidget

from app.estimation_controller import EstimationController
from core.estimation import STATUS_NAMES, PixelObservations

#: colours of the observation kinds (table rows and plot markers)
KIND_COLOURS = {"diffuse": (70, 140, 255), "specular": (255, 150, 30), "none": (150, 150, 150),
                "shadowed": (120, 60, 170)}
CURVE_COLOUR = (230, 40, 40)


def _fmt(values: tuple[float, ...]) -> str:
    return ", ".join("-" if not np.isfinite(v) else f"{v:.4g}" for v in values)


class PixelInspector(QWidget):
    """Values, lights and the fit of one pixel (follows :meth:`show_pixel`)."""

    def __init__(self, controller: EstimationController, parent: QWidget | None = None):
        super().__init__(parent)
        self.controller = controller
        self.pinned: tuple[int, int] | None = None
        self.pixel: tuple[int, int] | None = None
        lay = QVBoxLayout(self)
        lay.setContentsMargins(2, 2, 2, 2)
        self.title = QLabel("move the cursor over a map")
        self.title.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Fixed)
        self.values = QTableWidget(0, 2)
        self.values.setHorizontalHeaderLabels(["map", "value"])
        self.lights = QTableWidget(0, 5)
        self.lights.setHorizontalHeaderLabels(["light", "seen as", "theta deg", "captured RGB", "why"])
        for t in (self.values, self.lights):
            t.verticalHeader().hide()
            t.horizontalHeader().setStretchLastSection(True)
            t.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        self.plot = pg.PlotWidget(background="w")
        self.plot.setLabel("bottom", "theta (deg)")
        self.plot.setLabel("left", "reduced value z")
        self.plot.addLegend(offset=(-5, 5))
        self.plot.setMinimumHeight(120)
        for side in ("bottom", "left"):
            self.plot.getAxis(side).enableAutoSIPrefix(False)   # degrees stay degrees (no "x0.001")
        self._empty_range()
        self.curve = self.plot.plot([], [], pen=pg.mkPen(CURVE_COLOUR, width=2), name="fitted Torrance-Sparrow")
        self.scatter = {kind: self.plot.plot([], [], pen=None, symbol="o", symbolSize=9,
                                             symbolBrush=pg.mkBrush(*c), symbolPen=pg.mkPen("k"), name=kind)
                        for kind, c in KIND_COLOURS.items() if kind != "shadowed"}
        dash = pg.mkPen((90, 90, 90), style=Qt.PenStyle.DashLine)
        self.th_lines = (pg.InfiniteLine(angle=90, pen=dash, label="th2", labelOpts={"position": 0.9}),
                         pg.InfiniteLine(angle=90, pen=dash, label="th1", labelOpts={"position": 0.9}))
        for line in self.th_lines:
            self.plot.addItem(line)
        split = QSplitter(Qt.Orientation.Vertical)
        for w in (self.plot, self.lights, self.values):
            split.addWidget(w)
        split.setSizes([220, 150, 130])
        lay.addWidget(self.title)
        lay.addWidget(split, 1)
        controller.inspection_changed.connect(lambda _: self.refresh())
        controller.maps_changed.connect(lambda _: self.refresh())

    # ------------------------------------------------------------ cursor
    def follow(self, h: int, k: int) -> None:
        """The cursor moved to (h, k): show it unless a pixel is pinned."""
        if self.pinned is None:
            self.show_pixel(h, k)

    def pin(self, h: int, k: int) -> None:
        """Keep pixel (h, k) shown (a second click anywhere follows the cursor again)."""
        self.pinned = None if self.pinned is not None else (h, k)
        self.show_pixel(h, k)

    def refresh(self) -> None:
        if self.pixel is not None:
            self.show_pixel(*self.pixel)

    def show_pixel(self, h: int, k: int) -> None:
        """Show every map value and the observations of pixel (h, k)."""
        self.pixel = (h, k)
        values = self.controller.values_at(h, k)
        self.values.setRowCount(len(values))
        for r, (name, v) in enumerate(values.items()):
            if name == "status" and np.isfinite(v[0]):
                text = f"{int(v[0])} ({STATUS_NAMES[int(v[0])]})"
            else:
                text = _fmt(v)
            self.values.setItem(r, 0, QTableWidgetItem(name))
            self.values.setItem(r, 1, QTableWidgetItem(text))
        obs = self.controller.pixel(h, k)
        pin = " (pinned: click to follow the cursor)" if self.pinned is not None else ""
        if obs is None:
            self.title.setText(f"row {h}, column {k}{pin}: the lights' classification is not ready")
            self._show_lights(None)
            return
        counts = ", ".join(f"{obs.count(kind)} {kind}" for kind in KIND_COLOURS)
        where = "" if obs.surface else " (no surface)"
        self.title.setText(f"row {h}, column {k}{where}{pin}: {len(obs.kinds)} lights: {counts}")
        self._show_lights(obs)

    def _empty_range(self) -> None:
        """No pixel shown: theta over 0-90 degrees, z over 0-1 (autorange on the th lines alone spans +/-400)."""
        self.plot.setRange(xRange=(0.0, 90.0), yRange=(0.0, 1.0), padding=0.02)

    def _show_lights(self, obs: PixelObservations | None) -> None:
        n = 0 if obs is None else len(obs.kinds)
        self.lights.setRowCount(n)
        if obs is None:
            self.curve.setData([], [])
            for s in self.scatter.values():
                s.setData([], [])
            self._empty_range()
            return
        for r in range(n):
            kind = obs.kinds[r]
            cells = (str(int(obs.lights[r])), kind, _fmt((float(obs.theta_deg[r]),)), _fmt(tuple(obs.value[r])),
                     obs.reasons[r])
            for c, text in enumerate(cells):
                item = QTableWidgetItem(text)
                if c == 1:
                    item.setBackground(QColor(*KIND_COLOURS[kind]))
                self.lights.setItem(r, c, item)
        for kind, s in self.scatter.items():
            m = np.array([x == kind for x in obs.kinds], bool) & np.isfinite(obs.reduced)
            s.setData(obs.theta_deg[m], obs.reduced[m])
        self.curve.setData(obs.curve_theta_deg, obs.curve)
        self.plot.enableAutoRange()
        insp = self.controller.inspection
        if insp is not None:
            self.th_lines[0].setPos(insp.th2_deg)
            self.th_lines[1].setPos(insp.th1_deg)
