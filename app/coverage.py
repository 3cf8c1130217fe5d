"""The coverage panel: the two coverage maps and the two coverage curves, live.

Maps: times each pixel is seen diffuse-only and strongly specular by the
lights chosen so far (:func:`core.selection.count_map_image`, shown as a
QImage).  Curves (the paper's Fig. 8(e, f)): the ratio after each chosen
light, the greedy order continued over every candidate as reference, and the
all-candidate ratio as a dashed line; drawn with QPainter.
"""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QPointF, QRect, QSize, Qt
from PySide6.QtGui import QColor, QImage, QPainter, QPaintEvent, QPen, QPixmap, QPolygonF
from PySide6.QtWidgets import QGridLayout, QLabel, QSizePolicy, QWidget

from app.live_selection import Reference
from app.panels import saved_line
from app.selection_controller import SelectionController
from core.selection import COLOURS, Step, count_map_image


def to_qimage(rgb: np.ndarray) -> QImage:
    """A QImage copy of an (H, W, 3) uint8 array."""
    a = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w, _ = a.shape
    return QImage(a.data, w, h, 3 * w, QImage.Format.Format_RGB888).copy()


class MapLabel(QLabel):
    """A coverage map drawn to fit the label (nearest neighbour, aspect kept), never wider than the dock allows.

    A plain QLabel's minimum size is its pixmap's: a 128 x 64 session's maps (256 px each at scale 2) widened
    the right dock column and a 1024 px window grew past its screen.
    """

    def __init__(self, text: str, parent: QWidget | None = None):
        super().__init__(text, parent)
        self.setAlignment(Qt.AlignmentFlag.AlignCenter)

    def minimumSizeHint(self) -> QSize:
        return QSize(128, 64)

    def sizeHint(self) -> QSize:
        return QSize(128, 64)

    def paintEvent(self, e: QPaintEvent) -> None:
        pix = self.pixmap()
        if pix.isNull():
            super().paintEvent(e)
            return
        size = pix.size().scaled(self.size(), Qt.AspectRatioMode.KeepAspectRatio)
        x, y = (self.width() - size.width()) // 2, (self.height() - size.height()) // 2
        painter = QPainter(self)
        painter.drawPixmap(x, y, size.width(), size.height(), pix)
        painter.end()


class CurvePlot(QWidget):
    """Ratio against number of lights: selected (red), greedy over all (blue), all-candidate level (dashed)."""

    def __init__(self, title: str, parent: QWidget | None = None):
        super().__init__(parent)
        self.title = title
        self.selected: list[float] = []
        self.reference: list[float] = []
        self.level: float | None = None
        self.n_max = 60
        self.peers: list[CurvePlot] = []          # plots beside this one: their 100 % lines at one height
        self.setMinimumSize(160, 130)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)

    def sizeHint(self) -> QSize:
        return QSize(280, 170)

    def title_rect(self) -> QRect:
        """Where the title is drawn: wrapped to the width, centred (one line, cut at both ends, in a narrow dock)."""
        flags = Qt.AlignmentFlag.AlignHCenter | Qt.AlignmentFlag.AlignTop | Qt.TextFlag.TextWordWrap
        return self.fontMetrics().boundingRect(QRect(2, 2, max(1, self.width() - 4), 10 * self.height()), flags,
                                               self.title)

    def _to_px(self, k: float, r: float) -> QPointF:
        """Widget position of ratio ``r`` after ``k`` lights (the top below the title's lines), px."""
        top = max(20.0, max(c.title_rect().bottom() for c in (self, *self.peers)) + 8.0)   # level with the peers
        left, right, bottom = 34.0, self.width() - 8.0, self.height() - 20.0
        return QPointF(left + k * (right - left) / max(1, self.n_max), bottom - r * (bottom - top))

    def paintEvent(self, e: QPaintEvent) -> None:
        p = QPainter(self)
        p.setRenderHint(QPainter.RenderHint.Antialiasing)
        p.fillRect(self.rect(), QColor(255, 255, 255))
        p.setPen(QColor(0, 0, 0))
        p.drawText(self.title_rect(), Qt.AlignmentFlag.AlignHCenter | Qt.TextFlag.TextWordWrap, self.title)
        for g in range(0, 11):
            a, b = self._to_px(0, g / 10), self._to_px(self.n_max, g / 10)
            p.setPen(QColor(150, 150, 150) if g in (0, 10) else QColor(215, 215, 215))
            p.drawLine(a, b)
            if g % 5 == 0:
                p.setPen(QColor(0, 0, 0))
                p.drawText(QPointF(2, a.y() + 4), f"{g * 10}%")
        tick = 5 if self.n_max <= 30 else 10
        p.setPen(QColor(0, 0, 0))
        for k in range(0, self.n_max + 1, tick):
            a = self._to_px(k, 0)
            p.drawLine(a, a + QPointF(0, 4))
            p.drawText(a + QPointF(-6, 16), str(k))
        if self.level is not None:
            pen = QPen(QColor(*COLOURS["all"]), 1, Qt.PenStyle.DashLine)
            p.setPen(pen)
            p.drawLine(self._to_px(0, self.level), self._to_px(self.n_max, self.level))
        for values, colour in ((self.reference, COLOURS["greedy"]), (self.selected, COLOURS["selected"])):
            if values:
                p.setPen(QPen(QColor(*colour), 2))
                p.drawPolyline(QPolygonF([self._to_px(k, r) for k, r in enumerate([0.0, *values])]))
        p.end()


class CoveragePanel(QWidget):
    """Coverage maps and curves, following a :class:`SelectionController`."""

    def __init__(self, selection: SelectionController, parent: QWidget | None = None, *, map_scale: int = 2):
        super().__init__(parent)
        self.selection = selection
        self.map_scale = map_scale
        self.surface: np.ndarray | None = None
        lay = QGridLayout(self)
        self.diffuse_map = MapLabel("diffuse-only coverage")
        self.specular_map = MapLabel("strong-specular coverage")
        self.diffuse_curve = CurvePlot("seen diffuse-only >= 1x")
        self.specular_curve = CurvePlot("seen strongly specular >= 2x")
        self.caption = QLabel("run the selection to see the coverage")
        self.caption.setWordWrap(True)         # a long caption had widened the panel past its dock (cut across)
        for col, text in enumerate(("times seen diffuse-only", "times seen strongly specular")):
            head = QLabel(text)
            head.setWordWrap(True)             # on two lines in a narrow dock (the column fits 1024 px windows)
            lay.addWidget(head, 0, col)
        lay.addWidget(self.diffuse_map, 1, 0)
        lay.addWidget(self.specular_map, 1, 1)
        self.diffuse_curve.peers, self.specular_curve.peers = [self.specular_curve], [self.diffuse_curve]
        lay.addWidget(self.diffuse_curve, 2, 0)
        lay.addWidget(self.specular_curve, 2, 1)
        lay.addWidget(self.caption, 3, 0, 1, 2)
        selection.reference.connect(self.on_reference)
        selection.step.connect(self.on_step)
        selection.steps_replaced.connect(self.on_steps_replaced)

    def on_reference(self, ref: Reference) -> None:
        self.surface = ref.surface
        for curve, level, values in ((self.diffuse_curve, ref.diffuse_all, ref.diffuse_curve),
                                     (self.specular_curve, ref.specular_all, ref.specular_curve)):
            curve.n_max, curve.level, curve.reference, curve.selected = ref.n_lights, level, list(values), []
            curve.update()
        zero = np.zeros(ref.surface.shape, np.int32)
        self._show_maps(zero, zero)
        self.caption.setText(f"all {ref.n_lights} candidates: diffuse {100 * ref.diffuse_all:.1f} %, "
                             f"specular {100 * ref.specular_all:.1f} %")

    def on_step(self, step: Step) -> None:
        self._show([*self.diffuse_curve.selected, step.diffuse_ratio],
                   [*self.specular_curve.selected, step.specular_ratio], step, f"light {step.light}, {step.purpose}")

    def on_steps_replaced(self, steps: list[Step]) -> None:
        """The lights kept after a run, or none (another session): the maps and curves start over."""
        if steps:
            self._show([st.diffuse_ratio for st in steps], [st.specular_ratio for st in steps], steps[-1],
                       "the lights kept")
            return
        self.surface = None
        for curve in (self.diffuse_curve, self.specular_curve):
            curve.selected, curve.reference, curve.level = [], [], None
            curve.update()
        for lab, text in ((self.diffuse_map, "diffuse-only coverage"), (self.specular_map, "strong-specular coverage")):
            lab.setPixmap(QPixmap())
            lab.setText(text)
        saved = saved_line(self.selection.saved)      # a reopened session's selection: its lights, not its maps
        self.caption.setText(f"{saved}; run the selection to see its coverage" if saved else
                             "run the selection to see the coverage")

    def _show(self, diffuse: list[float], specular: list[float], last: Step, what: str) -> None:
        """Curves of the selected ratios, the maps and caption of the ``last`` step."""
        self.diffuse_curve.selected, self.specular_curve.selected = diffuse, specular
        self.diffuse_curve.update()
        self.specular_curve.update()
        self._show_maps(last.diffuse_count, last.specular_count)
        self.caption.setText(f"{last.number} light(s): diffuse {100 * last.diffuse_ratio:.1f} %, "
                             f"specular {100 * last.specular_ratio:.1f} % ({what})")

    def _show_maps(self, diffuse: np.ndarray, specular: np.ndarray) -> None:
        if self.surface is None:
            return
        for lab, count, vmax in ((self.diffuse_map, diffuse, 4), (self.specular_map, specular, 4)):
            img = to_qimage(count_map_image(count, self.surface, vmax=vmax, scale=self.map_scale))
            lab.setPixmap(QPixmap.fromImage(img))
