"""Screenshots of the maps view and the pixel inspector in a real window on (X)vfb, checked for content.

Written like those of ``test_screenshots.py``: to ``out/screenshots/`` or to
``$REFLECTSCAN_SCREENSHOTS`` (``REFLECTSCAN_SCREENSHOTS=docs/images``
refreshes the pictures of docs/gui.md and the README).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PySide6.QtGui import QImage

from core.estimation import estimate_job
from core.progress import run
from core.session import Session, write_png
from core.sim import simulate_session
from tests.app.test_screenshots import near, screenshot_dir
from tests.app.test_workflow import open_wait

LIGHTS = [2, 3, 26, 27, 14, 44, 45, 15, 56, 57]


def grab(widget: Any) -> np.ndarray:
    """(H, W, 3) uint8 picture of a widget as it is drawn."""
    img = widget.grab().toImage().convertToFormat(QImage.Format.Format_RGB888)
    arr = np.frombuffer(img.constBits(), np.uint8).reshape(img.height(), img.bytesPerLine())
    return arr[:, :3 * img.width()].reshape(img.height(), img.width(), 3).copy()   # img owns the memory


def colours(img: np.ndarray) -> int:
    """Number of distinct colours."""
    return len(np.unique(img.reshape(-1, 3), axis=0))


@pytest.mark.gui
def test_maps_view_and_pixel_inspector_screenshots(qtbot: Any, make_window: Any, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HOME", str(tmp_path))            # the pictures name ~/duck, not /tmp/pytest-...
    from app.inspector import CURVE_COLOUR, KIND_COLOURS

    folder = tmp_path / "duck"
    simulate_session(folder, "duck", size=(128, 64), lights=LIGHTS, interreflection=False)
    run(estimate_job(Session.open(folder), "radiosity"))
    win = make_window(None, None)
    win.resize(1600, 1000)
    assert open_wait(qtbot, win, folder)
    qtbot.waitUntil(lambda: win.estimation.inspection is not None, timeout=30000)
    left, right = win.maps_view.panes
    assert left.name == "albedo" and right.name == "sigma"
    win.docks["maps"].raise_()
    # a pixel seen strongly specular by several lights, with a direct fit
    insp = win.estimation.inspection
    status = win.estimation.maps["status"]
    h, k = np.argwhere((insp.specular_count >= 3) & (status == 1))[0]
    (x0, x1), _ = win.inspector.plot.viewRange()
    assert -5 < x0 <= 0 and 90 <= x1 < 95                  # no pixel yet: 0-90 deg (autorange gave +/-400 x 0.001)
    left.hovered.emit(int(h), int(k))
    win.maps_view.panes[0].clicked.emit(int(h), int(k))
    qtbot.wait(300)
    maps = grab(win.docks["maps"])
    ins = grab(win.docks["inspector"])
    out = screenshot_dir()
    out.mkdir(parents=True, exist_ok=True)
    write_png(out / "maps.png", maps)
    write_png(out / "inspector.png", ins)
    write_png(out / "window_estimation.png", grab(win))
    # the maps: two different pictures with many colours (the duck's albedo, its roughness)
    half = maps.shape[1] // 2
    a, b = maps[:, :half], maps[:, half:]
    assert colours(a) > 200 and colours(b) > 200, (colours(a), colours(b))
    assert np.abs(a[:, :b.shape[1]].astype(int) - b[:, :a.shape[1]].astype(int)).mean() > 5
    assert near(maps, (255, 80, 80), 20) > 20                # the cursor lines
    # the inspector: the fitted curve and the specular and diffuse observations are drawn
    assert near(ins, CURVE_COLOUR, 30) > 30
    assert near(ins, KIND_COLOURS["specular"], 30) > 20      # markers, and the table's cells
    assert near(ins, KIND_COLOURS["diffuse"], 30) > 20
    assert win.inspector.pinned == (h, k)
