"""The maps view: two parameter maps side by side in the cylindrical image grid (pyqtgraph ImageView).

Each pane picks one of the controller's maps (albedo RGB, Ks, sigma, status,
coverage counts, residuals, differences), shows it with a colour map and a
colour bar whose range can be dragged or typed, and zooms and pans with the
mouse (wheel, drag; right-click for more).  The two panes' axes are linked
and the cursor is drawn in both; the pixel under it is emitted as
:attr:`MapsView.hovered` (a click emits :attr:`MapsView.clicked`).  Image x is
the column ``k``, y the row ``h`` (row 0 at the top), as in the files.
"""

from __future__ import annotations

import math

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF, Signal
from PySide6.QtGui import QResizeEvent
from PySide6.QtWidgets import QComboBox, QDoubleSpinBox, QHBoxLayout, QLabel, QSizePolicy, QVBoxLayout, QWidget

from app.estimation_controller import EstimationController
from core.estimation import BASE_MAPS, STATUS_COLOURS, STATUS_NAMES, display_range

pg.setConfigOptions(imageAxisOrder="row-major", antialias=True)
COLOUR_MAPS = ("viridis", "inferno", "cividis", "turbo", "CET-D1")
#: the order of the pickers: the contract's maps, coverage, residuals, then the rest by name
ORDER = (*BASE_MAPS, "diffuse count", "specular count", "residual RMS")
#: stops of the colour maps
STOPS = 16
CURSOR_PEN = pg.mkPen((255, 80, 80), width=1)


def status_legend() -> str:
    """The status map's colours, each with its name (rich text: a coloured square per code)."""
    return "&nbsp; ".join(f'<span style="color: rgb({r}, {g}, {b})">&#9632;</span>&nbsp;{name}'
                          for (r, g, b), name in zip(STATUS_COLOURS.tolist(), STATUS_NAMES, strict=True))


def value_text(name: str, v: object) -> str:
    """A map's value at a pixel as the readout says it: numbers, a status code with its name."""
    values = np.atleast_1d(np.asarray(v, np.float64))
    if name == "status" and values.size == 1 and np.isfinite(values[0]) and 0 <= values[0] < len(STATUS_NAMES):
        return f"{int(values[0])} ({STATUS_NAMES[int(values[0])]})"
    return ", ".join(f"{x:.4g}" for x in values)


def colour_map(name: str) -> pg.ColorMap:
    """The named colour map (16 stops are plenty for a colour bar)."""
    if name == "status":
        return pg.ColorMap(np.linspace(0.0, 1.0, len(STATUS_COLOURS)), STATUS_COLOURS)
    full = pg.colormap.get(name)
    pos = np.linspace(0.0, 1.0, STOPS)
    return pg.ColorMap(pos, full.map(pos, mode="byte"))


def ordered(names: list[str]) -> list[str]:
    first = [n for n in ORDER if n in names]
    return first + sorted(n for n in names if n not in ORDER)


class MapPane(QWidget):
    """One map with its picker, colour map and range.

    Signals
    -------
    hovered(int, int) : the pixel (h, k) under the cursor changed.
    clicked(int, int) : a pixel was clicked.
    """

    hovered = Signal(int, int)
    clicked = Signal(int, int)

    def __init__(self, default: str, parent: QWidget | None = None):
        super().__init__(parent)
        self.wanted = default
        self.name = ""
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        row = QHBoxLayout()
        self.picker = QComboBox()
        self.picker.setMinimumContentsLength(10)
        self.cmap = QComboBox()
        self.cmap.addItems(list(COLOUR_MAPS))
        self.lo = QDoubleSpinBox(decimals=4, minimum=-1e6, maximum=1e6)
        self.hi = QDoubleSpinBox(decimals=4, minimum=-1e6, maximum=1e6)
        self.lo.setToolTip("lowest value of the colour bar (or drag its ends)")
        self.hi.setToolTip("highest value of the colour bar")
        for w in (self.picker, self.cmap, self.lo, self.hi):
            w.setMinimumWidth(40)
            w.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Fixed)
            row.addWidget(w, 2 if w is self.picker else 1)
        lay.addLayout(row)
        self.graphics = pg.GraphicsLayoutWidget()
        self.graphics.setMinimumSize(150, 110)
        self.plot = self.graphics.addPlot(row=0, col=0)
        self.plot.setLabel("bottom", "column k")
        self.plot.setLabel("left", "row h")
        self.plot.setAspectLocked(True)
        self.plot.invertY(True)
        self.item = pg.ImageItem()
        self.plot.addItem(self.item)
        # the colour bar: drag its ends (or type the range above) to change the range shown
        self.bar = pg.ColorBarItem(values=(0.0, 1.0), width=14, colorMap=colour_map(COLOUR_MAPS[0]),
                                   interactive=True, colorMapMenu=False)
        self.bar.setImageItem(self.item, insert_in=self.plot)
        lay.addWidget(self.graphics, 1)
        self.vline = pg.InfiniteLine(angle=90, pen=CURSOR_PEN)
        self.hline = pg.InfiniteLine(angle=0, pen=CURSOR_PEN)
        for line in (self.vline, self.hline):
            line.setVisible(False)
            self.plot.addItem(line, ignoreBounds=True)
        self.readout = QLabel("")
        # a text of any length never re-lays the window out (that renders the 3-D view again)
        self.readout.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Fixed)
        lay.addWidget(self.readout)
        #: what the status map's colours mean, under it only; a line of its own in every pane, so that both
        #: panes keep one height (their axes are linked and aspect-locked)
        self.legend = QLabel("")
        self.legend.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Fixed)
        self.legend.setFixedHeight(self.legend.fontMetrics().height() + 2)
        lay.addWidget(self.legend)
        self._pixel = (-1, -1)
        self._cmap_key = ""
        self.user_range = False
        self.plot.vb.sigRangeChangedManually.connect(lambda *_: setattr(self, "user_range", True))
        self.cmap.currentTextChanged.connect(self._apply_cmap)
        self.lo.editingFinished.connect(self._typed_range)
        self.hi.editingFinished.connect(self._typed_range)
        self.bar.sigLevelsChanged.connect(self._levels_changed)
        self.graphics.scene().sigMouseMoved.connect(self._moved)
        self.graphics.scene().sigMouseClicked.connect(self._clicked)

    # ------------------------------------------------------------ content
    @property
    def image(self) -> np.ndarray | None:
        """The array shown (as given: the map's own values)."""
        return self.item.image

    def set_names(self, names: list[str]) -> None:
        """Offer ``names`` in the picker, showing the map last chosen whenever it is offered."""
        if names == [self.picker.itemText(i) for i in range(self.picker.count())]:
            return
        self.picker.blockSignals(True)
        self.picker.clear()
        self.picker.addItems(names)
        # the map last chosen (or the default) when offered, else the first: it comes back once offered again
        pick = self.wanted if self.wanted in names else (names or [""])[0]
        self.picker.setCurrentText(pick)
        self.picker.blockSignals(False)

    def show_map(self, name: str, img: np.ndarray | None) -> None:
        """Show ``img`` under ``name`` (its default range; the same range again if only the data changed)."""
        if img is None:
            self.item.clear()
            self.item.image = None
            self.name = ""
            self.readout.setText("no map")
            self.legend.setText("")
            return
        same = name == self.name and self.image is not None and self.image.shape == img.shape
        levels = self.levels() if same else display_range(name, img)
        first = self.image is None
        self.item.setImage(img, autoLevels=False, levels=levels)
        self.name = name
        self.legend.setText(status_legend() if name == "status" else "")
        self._apply_cmap()
        self.bar.setLevels(levels)
        self._show_levels(*levels)
        if first or not same:
            self.user_range = False
        self.fit()

    def fit(self) -> None:
        """Show the whole map, unless the operator has zoomed or panned since it was shown."""
        if self.image is not None and not self.user_range:
            self.plot.autoRange(padding=0.02)

    def resizeEvent(self, e: QResizeEvent) -> None:
        super().resizeEvent(e)
        self.fit()

    def levels(self) -> tuple[float, float]:
        lo, hi = self.bar.levels()
        return float(lo), float(hi)

    def set_levels(self, lo: float, hi: float) -> None:
        self.bar.setLevels((float(lo), float(hi)))

    def _apply_cmap(self, *_: object) -> None:
        key = "status" if self.name == "status" else self.cmap.currentText()
        if key == self._cmap_key:                   # setting a colour map rebuilds the colour bar: 0.1 s
            return
        self._cmap_key = key
        self.bar.setColorMap(colour_map(key))

    def _typed_range(self) -> None:
        if self.hi.value() > self.lo.value():
            self.set_levels(self.lo.value(), self.hi.value())

    def _levels_changed(self, *_: object) -> None:
        self._show_levels(*self.levels())

    def _show_levels(self, lo: float, hi: float) -> None:
        for box, v in ((self.lo, lo), (self.hi, hi)):
            box.blockSignals(True)
            box.setValue(v)
            box.blockSignals(False)

    # ------------------------------------------------------------- cursor
    def pixel_at(self, scene_pos: QPointF) -> tuple[int, int] | None:
        """The pixel (h, k) at a scene position, None off the image."""
        if self.image is None or not self.plot.vb.sceneBoundingRect().contains(scene_pos):
            return None
        p = self.plot.vb.mapSceneToView(scene_pos)
        h, k = math.floor(p.y()), math.floor(p.x())
        if 0 <= h < self.image.shape[0] and 0 <= k < self.image.shape[1]:
            return h, k
        return None

    def set_cursor(self, h: int, k: int) -> None:
        """Draw the cursor on pixel (h, k)'s centre (hidden for a negative h)."""
        for line in (self.vline, self.hline):
            line.setVisible(h >= 0)
        if h >= 0:
            self.vline.setPos(k + 0.5)
            self.hline.setPos(h + 0.5)
            if self.image is not None:
                text = value_text(self.name, self.image[h, k])
                self.readout.setText(f"{self.name} at row {h}, column {k}: {text}")

    def _moved(self, pos: QPointF) -> None:
        px = self.pixel_at(pos)
        if px is not None and px != self._pixel:
            self._pixel = px
            self.hovered.emit(*px)

    def _clicked(self, ev: object) -> None:
        px = self.pixel_at(ev.scenePos())
        if px is not None:
            self.clicked.emit(*px)


class MapsView(QWidget):
    """Two :class:`MapPane` side by side with linked axes and cursors, fed by the controller's maps.

    Signals
    -------
    hovered(int, int), clicked(int, int) : the pixel (h, k) under the cursor / clicked, in either pane.
    """

    hovered = Signal(int, int)
    clicked = Signal(int, int)

    def __init__(self, controller: EstimationController, parent: QWidget | None = None):
        super().__init__(parent)
        self.controller = controller
        lay = QHBoxLayout(self)
        lay.setContentsMargins(2, 2, 2, 2)
        self.panes = (MapPane("albedo"), MapPane("sigma"))
        for p in self.panes:
            lay.addWidget(p, 1)
            p.picker.currentTextChanged.connect(lambda name, p=p: self._chosen(p, name))
            p.hovered.connect(self.set_cursor)
            p.hovered.connect(self.hovered)
            p.clicked.connect(self.clicked)
        self.panes[1].plot.setXLink(self.panes[0].plot)
        self.panes[1].plot.setYLink(self.panes[0].plot)
        # a zoom by hand in either pane is both panes' (else the other one's fit, at a re-layout,
        # would undo it through the link)
        for p in self.panes:
            p.plot.vb.sigRangeChangedManually.connect(self._zoomed_by_hand)
        self.cursor = (-1, -1)
        controller.maps_changed.connect(self.show_maps)

    def _zoomed_by_hand(self, *_: object) -> None:
        for p in self.panes:
            p.user_range = True

    def show_maps(self, maps: dict[str, np.ndarray]) -> None:
        """Offer ``maps`` in both pickers and redraw what each pane shows."""
        names = ordered(list(maps))
        for p in self.panes:
            p.set_names(names)
            self._pick(p, p.picker.currentText())

    def _chosen(self, pane: MapPane, name: str) -> None:
        if name:
            pane.wanted = name
        self._pick(pane, name)

    def _pick(self, pane: MapPane, name: str) -> None:
        img = self.controller.maps.get(name)
        if name == pane.name and img is pane.image and img is not None:
            return                                   # the same map: nothing to draw again
        pane.show_map(name, img)
        pane.set_cursor(*self.cursor)

    def set_cursor(self, h: int, k: int) -> None:
        """Draw the cursor at pixel (h, k) in both panes."""
        self.cursor = (h, k)
        for p in self.panes:
            p.set_cursor(h, k)
