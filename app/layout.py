"""The window's dock layout: panels that scroll when squeezed, and the sizes of the default layout.

The side docks' panels sit in :class:`Scrolled` areas, so that a small window
(1024 x 700) holds them all (the docks' minimum heights had added up past it:
the window grew to 1138 x 763, past a 768 px screen); :func:`fit_columns`
then gives each side dock the height its panel needs when the window has it.
"""

from __future__ import annotations

from typing import Any

from PySide6.QtCore import QSize, Qt, QTimer
from PySide6.QtWidgets import QDockWidget, QFrame, QScrollArea, QStyle, QWidget

#: default widths of the left and right dock columns and height of the log, px; the docks' own minimum
#: widths (about 360 px each) bind first, so a 1280 px wide window leaves the 3-D view about 530 px
LEFT_RIGHT_WIDTH = (330, 350)
LOG_HEIGHT = 120
#: height of the maps when they first appear, px, if the side columns leave it
MAPS_HEIGHT = 360
#: heights of a tab bar below tabbed docks and of a separator between docks, px (Fusion's, measured)
TAB_BAR, SEPARATOR = 26, 6
#: room kept for a line a panel may grow by (a result wrapping once more), px
SLACK = 16
#: the side columns, top to bottom, by the raised dock of each tab group
COLUMNS = (("devices", "scan", "selection"), ("candidates", "coverage"), ("candidates", "relight"))


class Scrolled(QScrollArea):
    """A dock's panel, scrolled up and down when the dock is shorter than the panel, never across.

    Its minimum width is the panel's (and the scroll bar's), its minimum height small: minimum sizes beyond
    the window's make Qt grow it, and lay it out again at every label change.
    """

    def __init__(self, panel: QWidget, parent: QWidget | None = None):
        super().__init__(parent)
        self.setWidgetResizable(True)
        self.setFrameShape(QFrame.Shape.NoFrame)
        self.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.setWidget(panel)

    def minimumSizeHint(self) -> QSize:
        bar = self.style().pixelMetric(QStyle.PixelMetric.PM_ScrollBarExtent)
        return QSize(self.widget().minimumSizeHint().width() + bar, 60)


def whole_height(dock: QDockWidget) -> int:
    """Height of ``dock`` (px) showing its panel whole: its title bar and the panel's minimum height."""
    area = dock.widget()
    panel = area.widget() if isinstance(area, QScrollArea) else area
    return dock.minimumSizeHint().height() - area.minimumSizeHint().height() + panel.minimumSizeHint().height()


def column_height(win: Any, names: tuple[str, ...]) -> int:
    """Height (px) a side column needs to show the panels of its docks ``names`` whole."""
    return TAB_BAR + SLACK + sum(whole_height(win.docks[n]) + SEPARATOR for n in names)


def fit_columns(win: Any) -> None:
    """Give each side dock but the last of its column the height its panel needs, the last the rest (at the next
    turn of the event loop, once the window has laid out the docks just shown)."""
    def fit() -> None:
        for names in COLUMNS[:2]:       # the right column's tabs share one height: the coverage's stands for both
            docks = [win.docks[n] for n in names]
            sizes = [whole_height(d) for d in docks]
            sizes[-1] = max(sizes[-1], sum(d.height() for d in docks) - sum(sizes[:-1]))
            win.resizeDocks(docks, sizes, Qt.Orientation.Vertical)
    QTimer.singleShot(0, win, fit)


def default_layout(win: Any) -> None:
    """Narrow dock columns and a short log, so the 3-D view gets the room left (a saved layout overrides them)."""
    d = win.docks
    win.resizeDocks([d["devices"], d["candidates"]], list(LEFT_RIGHT_WIDTH), Qt.Orientation.Horizontal)
    win.resizeDocks([d["log"]], [LOG_HEIGHT], Qt.Orientation.Vertical)


def maps_height(win: Any) -> int:
    """Height of the maps as they appear, px: :data:`MAPS_HEIGHT`, less what the side columns need to show their
    panels whole (the maps had squeezed them to scroll at 1280 x 860), at least :data:`LOG_HEIGHT`."""
    free = win.height() - win.menuBar().height() - win.statusBar().height() - SEPARATOR
    need = max(column_height(win, names) for names in COLUMNS if all(n in win.docks for n in names))
    return max(LOG_HEIGHT, min(MAPS_HEIGHT, free - need))
