"""The window at its default size (1280 x 860) and at a small one (1024 x 700), with a session's maps shown.

At 1024 x 700 the docks' minimum sizes had added up past the window: Qt grew it to 1138 x 763 (past a
768 px screen), and a 128 x 64 session's coverage maps widened it further.  Now the side panels scroll
when squeezed, and at the default size the maps leave the side panels their whole height.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from app.layout import Scrolled, whole_height
from tests.app.test_estimation import simulate
from tests.app.test_workflow import open_wait, wait_job

TIMEOUT = 60000


def title_fits(curve: Any) -> None:
    """The curve's title lies within the plot's width and above its top line (one line, it was cut at both ends
    of a narrow plot: 'seen strongly specular >= 2x' at 1024 x 700)."""
    r = curve.title_rect()
    assert r.left() >= 0 and r.right() < curve.width(), (curve.title, r, curve.width())
    assert curve._to_px(0, 1.0).y() > r.bottom(), (curve.title, r)
    assert curve._to_px(0, 0.0).y() - curve._to_px(0, 1.0).y() >= 40          # room left for the curve


def test_a_narrow_curve_wraps_its_title(qtbot: Any) -> None:
    from app.coverage import CurvePlot
    curve = CurvePlot("seen strongly specular >= 2x")
    qtbot.addWidget(curve)
    curve.resize(130, 130)
    assert curve.fontMetrics().horizontalAdvance(curve.title) > 126     # one line: cut
    title_fits(curve)
    assert curve.title_rect().height() >= 2 * curve.fontMetrics().lineSpacing() - 1
    curve.resize(400, 170)
    title_fits(curve)
    assert curve.title_rect().height() < 2 * curve.fontMetrics().lineSpacing()       # wide: one line


def test_the_window_takes_1024_x_700_and_leaves_panels_whole_at_1280_x_860(qtbot: Any, make_window: Any,
                                                                            tmp_path: Path) -> None:
    folder = simulate(tmp_path / "duck", size=(128, 64))        # 8 textures and the simulator's ground truth
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder, timeout=TIMEOUT)
    qtbot.waitUntil(lambda: win.docks["maps"].isVisible(), timeout=TIMEOUT)
    wait_job(qtbot, win, "selection", win.selection_panel.run_button.click, timeout=TIMEOUT)
    assert not win.coverage.diffuse_map.pixmap().isNull()      # the 128 x 64 coverage maps are shown
    qtbot.wait(200)
    assert win.size().toTuple() == (1280, 860)
    for name in ("devices", "scan", "candidates"):             # the maps took what the side columns left
        d = win.docks[name]
        assert d.height() >= whole_height(d), f"{name}: {d.height()} px of {whole_height(d)}"
    for size in ((1024, 700), (1280, 860)):
        win.resize(*size)
        qtbot.wait(300)
        assert win.size().toTuple() == size
        assert win.minimumSizeHint().width() <= 1024 and win.minimumSizeHint().height() <= 700
        assert win.view.width() >= 250                            # the 3-D view keeps some room
        win.docks["coverage"].raise_()
        qtbot.wait(200)
        for curve in (win.coverage.diffuse_curve, win.coverage.specular_curve):
            title_fits(curve)
        assert win.coverage.diffuse_curve._to_px(0, 1.0).y() == win.coverage.specular_curve._to_px(0, 1.0).y()
    win.docks["coverage"].raise_()
    qtbot.wait(200)
    # the coverage panel within its dock (its caption had widened it past the dock) and its maps whole, not
    # under the curves (6 px tall in the layout)
    cov = win.coverage
    assert cov.width() <= win.docks["coverage"].width()
    for m, curve in ((cov.diffuse_map, cov.diffuse_curve), (cov.specular_map, cov.specular_curve)):
        assert m.height() >= 64 and curve.geometry().top() > m.geometry().bottom()
    win.docks["estimation"].raise_()
    qtbot.wait(200)
    # the side panels scroll up and down, never across: none is drawn narrower than it needs (the estimation
    # panel, 451 px wide, had been cut across in its 388 px dock)
    for d in win.docks.values():
        if isinstance(d.widget(), Scrolled) and d.isVisible():
            panel = d.widget().widget()
            assert panel.width() >= panel.minimumSizeHint().width(), d.objectName()
