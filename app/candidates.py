"""The candidate panel: the 60 light positions as they lie on the light panel.

Click a candidate to exclude it from the selection by hand (click again to
include it); double-click or right-click to move the light there.  Colours
follow the 3-D view (:mod:`app.view3d`): selected candidates carry their
number in selection order; those outside the light mover's travel are dark grey (orange when
a reopened session's saved selection names one), said in a legend below and in each one's tooltip.
"""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QEvent, QPointF, QRectF, QSize, Qt
from PySide6.QtGui import QColor, QFont, QHelpEvent, QMouseEvent, QPainter, QPaintEvent, QPen
from PySide6.QtWidgets import QToolTip, QWidget

from app.rig_controller import RigController
from app.selection_controller import SelectionController
from app.view3d import (
    CANDIDATE,
    CURRENT,
    EXCLUDED,
    SELECTED,
    SELECTED_UNREACHABLE,
    UNREACHABLE,
    UNREACHABLE_TEXT,
)

MARGIN = 18.0
#: height of the legend row below the candidates when some are outside the mover's travel, px
LEGEND_PX = 16.0
#: what a click does, the tooltip of the panel away from any candidate
HINT = "click: exclude / include a light; double-click or right-click: move the light there"


class CandidatePanel(QWidget):
    """The light panel seen from the object, as the 3-D view shows it (head +x to the left, +y up)."""

    def __init__(self, rig: RigController, selection: SelectionController, parent: QWidget | None = None):
        super().__init__(parent)
        self.rig = rig
        self.selection = selection
        self.setMinimumSize(220, 150)
        self.setMouseTracking(True)
        self.setToolTip(HINT)
        for sig in (rig.devices_changed, rig.light_moved, rig.session_changed, selection.step,
                    selection.steps_replaced, selection.reference, selection.excluded_changed,
                    selection.unreachable_changed):
            sig.connect(lambda *_: self.update())

    def sizeHint(self) -> QSize:
        return QSize(300, 200)

    # ---------------------------------------------------------- geometry
    def _layout(self) -> tuple[np.ndarray, float]:
        """(n, 2) widget centres of the candidates and the marker radius, px."""
        xy = np.asarray(self.rig.rig.lights_head, float)[:, :2]
        lo, hi = xy.min(0), xy.max(0)
        span = np.maximum(hi - lo, 1e-9)
        legend = LEGEND_PX if self.selection.unreachable else 0.0     # a row below the panel for the legend
        w, h = self.width() - 2 * MARGIN, self.height() - 2 * MARGIN - legend
        s = min(w / span[0], h / span[1])
        centre = np.array([self.width() / 2, (self.height() - legend) / 2])
        mid = (lo + hi) / 2
        # seen from the object, facing the head: the head frame's +x is on the viewer's left
        pos = np.column_stack([centre[0] - (xy[:, 0] - mid[0]) * s, centre[1] - (xy[:, 1] - mid[1]) * s])
        pitch = np.sort(np.linalg.norm(xy[:, None] - xy[None], axis=2) + np.eye(len(xy)) * 1e9, axis=1)[:, 0]
        radius = float(max(4.0, min(16.0, 0.38 * np.median(pitch) * s))) if len(xy) > 1 else 10.0
        return pos, radius

    def centre_of(self, light: int) -> QPointF:
        """Widget position of candidate ``light``."""
        pos, _ = self._layout()
        return QPointF(*pos[light])

    def light_at(self, p: QPointF) -> int | None:
        """The candidate under widget position ``p``, or None."""
        pos, r = self._layout()
        d = np.hypot(pos[:, 0] - p.x(), pos[:, 1] - p.y())
        i = int(np.argmin(d))
        return i if d[i] <= r * 1.3 else None

    def tooltip_of(self, light: int) -> str:
        """What candidate ``light`` is: selected, excluded, outside the mover's travel; then what a click does."""
        sel = self.selection
        said = []
        if light in sel.lights:
            said.append(f"selected ({sel.lights.index(light) + 1} of {len(sel.lights)})")
        if light in sel.excluded:
            said.append("excluded")
        if light in sel.unreachable:
            said.append(f"{UNREACHABLE_TEXT}: never chosen"
                        + (", and Capture selected refuses it" if light in sel.saved_unreachable() else ""))
        return f"candidate {light}" + (f": {'; '.join(said)}" if said else "") + f"\n{HINT}"

    # ------------------------------------------------------------ events
    def mousePressEvent(self, e: QMouseEvent) -> None:
        light = self.light_at(e.position())
        if light is None:
            return
        if e.button() == Qt.MouseButton.RightButton:
            self.rig.move_to(light)
        elif e.button() == Qt.MouseButton.LeftButton:
            self.selection.toggle_excluded(light)

    def event(self, e: QEvent) -> bool:
        if e.type() == QEvent.Type.ToolTip and isinstance(e, QHelpEvent):
            light = self.light_at(QPointF(e.pos()))
            QToolTip.showText(e.globalPos(), HINT if light is None else self.tooltip_of(light), self)
            return True
        return super().event(e)

    def mouseDoubleClickEvent(self, e: QMouseEvent) -> None:
        light = self.light_at(e.position())
        if light is not None:
            self.selection.toggle_excluded(light)   # undo the first click's toggle
            self.rig.move_to(light)

    def paintEvent(self, e: QPaintEvent) -> None:
        pos, r = self._layout()
        order = {light: i + 1 for i, light in enumerate(self.selection.lights)}
        p = QPainter(self)
        p.setRenderHint(QPainter.RenderHint.Antialiasing)
        p.fillRect(self.rect(), QColor(30, 30, 40))
        font = QFont(self.font())
        font.setPixelSize(max(8, int(r)))
        p.setFont(font)
        out = self.selection.unreachable
        for i, (x, y) in enumerate(pos):
            colour = CANDIDATE
            if i in self.selection.excluded:
                colour = EXCLUDED
            if i in out:
                colour = UNREACHABLE
            if i in order:
                colour = SELECTED_UNREACHABLE if i in out else SELECTED
            p.setBrush(QColor(*colour))
            p.setPen(QPen(QColor(*CURRENT), 3) if i == self.rig.light else QPen(QColor(10, 10, 10), 1))
            rect = QRectF(x - r, y - r, 2 * r, 2 * r)
            p.drawEllipse(rect)
            if i in self.selection.excluded:
                p.setPen(QPen(QColor(240, 240, 240), 1.5))
                p.drawLine(QPointF(x - r * 0.6, y - r * 0.6), QPointF(x + r * 0.6, y + r * 0.6))
                p.drawLine(QPointF(x - r * 0.6, y + r * 0.6), QPointF(x + r * 0.6, y - r * 0.6))
            if i in order:
                p.setPen(QColor(0, 0, 0))
                p.drawText(rect, Qt.AlignmentFlag.AlignCenter, str(order[i]))
        self._paint_legend(p)
        p.end()

    def _paint_legend(self, p: QPainter) -> None:
        """The legend of the candidates outside the mover's travel, in the bottom row (none: nothing)."""
        out = self.selection.unreachable
        if not out:
            return
        text = f"grey: {len(out)} {UNREACHABLE_TEXT}"
        if self.selection.saved_unreachable():
            text += " (orange: in the saved selection)"
        font = QFont(self.font())
        font.setPixelSize(11)
        p.setFont(font)
        p.setPen(QColor(220, 220, 220))
        p.drawText(QRectF(4, self.height() - LEGEND_PX - 2, self.width() - 8, LEGEND_PX),
                   Qt.AlignmentFlag.AlignLeft | Qt.AlignmentFlag.AlignVCenter,
                   p.fontMetrics().elidedText(text, Qt.TextElideMode.ElideRight, self.width() - 8))
