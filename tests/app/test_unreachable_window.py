"""A reopened session's saved selection (``selection.json``) that lists a light the connected mover cannot
reach (round 14: ``mover.unreachable``, docs/hardware.md): *Capture selected* refuses it in one message naming
the candidate, before anything moves, and captures nothing.  The candidates out of travel are drawn apart (dark
grey; orange when the saved selection names one) with the reason in the legends and tooltips, and a saved light
out of travel is said once in the log."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import pytest

from core.session import Session
from hardware.grbl import GrblMover
from hardware.grbl_emulator import GrblEmulator
from hardware.sim_devices import SimScanner
from tests.app.conftest import emulated_grbl
from tests.app.test_workflow import open_wait, wait_job

TIMEOUT = 30000
#: $130=200 with the rig's offset X -290: the candidates of columns X 0 and 50 (i % 6 in 0, 1) are out of travel
SHORT_X = frozenset(i for i in range(60) if i % 6 in (0, 1))


@pytest.fixture
def short_mover(source: Any) -> Iterator[tuple[GrblEmulator, GrblMover]]:
    """The real driver on an emulated Grbl whose X travel ($130=200) leaves :data:`SHORT_X` out."""
    with emulated_grbl(source.rig, {130: 200}) as pair:
        yield pair


def test_a_saved_selection_with_a_light_out_of_travel_is_refused_naming_it(qtbot: Any, make_window: Any, source: Any,
                                                                          short_mover: Any) -> None:
    emu, mover = short_mover
    assert mover.unreachable == SHORT_X
    win = make_window(SimScanner(source), mover)
    wait_job(qtbot, win, "range", win.rig.range_scan)
    root = win.rig.session.root
    (root / "selection.json").write_text(json.dumps({"lights": [3, 6, 13], "excluded": []}))
    win.new_session()
    assert open_wait(qtbot, win, root)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    assert win.selection.lights == [3, 6, 13]                # the saved selection, shown
    win.notifier.history.clear()
    sent = len(emu.lines_received)
    win.actions["capture"].trigger()
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    said = [p.message for p in win.notifier.history if not p.cancelled]
    assert len(said) == 1 and "light 6" in said[0] and "outside the controller's travel" in said[0], said
    assert "$H" not in emu.lines_received[sent:]             # nothing moved
    assert Session.open(root).lights == [] and not win.jobs.busy("capture")
    assert not win.rig.pending and "resume" not in win.notifier.history[-1].actions   # Resume would be refused again


def _pixel(win: Any, light: int) -> tuple[int, int, int]:
    """RGB at the middle of candidate ``light``'s marker on the candidate panel (its number is drawn there: a
    point beside it)."""
    panel = win.candidates
    img = panel.grab().toImage()
    c = panel.centre_of(light)
    _, r = panel._layout()
    col = img.pixelColor(int(c.x() + r * 0.5), int(c.y() + r * 0.5))
    return col.red(), col.green(), col.blue()


def test_the_candidates_out_of_travel_are_drawn_apart_with_the_reason(qtbot: Any, make_window: Any, source: Any,
                                                                    short_mover: Any) -> None:
    """The operator could not see which candidates the mover cannot reach (the selection just left them out):
    both views draw them dark grey, the 3-D view and the panel say why in a legend, each one's tooltip too."""
    from app.view3d import CANDIDATE, UNREACHABLE
    _, mover = short_mover
    win = make_window(SimScanner(source), mover)
    assert win.selection.unreachable == SHORT_X
    col = win.view.marker_colours()
    assert all(tuple(col[i]) == UNREACHABLE for i in SHORT_X)
    assert all(tuple(col[i]) == CANDIDATE for i in range(60) if i not in SHORT_X and i != win.rig.light)
    qtbot.waitUntil(lambda: "legend" in win.view.plotter.actors, timeout=TIMEOUT)
    assert "20 candidate(s) outside the mover's travel" in win.view.plotter.actors["legend"].GetText(0)
    assert _pixel(win, 0) == UNREACHABLE and _pixel(win, 2) == CANDIDATE
    assert "outside the mover's travel" in win.candidates.tooltip_of(6)
    assert "outside" not in win.candidates.tooltip_of(8) and win.candidates.tooltip_of(8).startswith("candidate 8")
    from PySide6.QtCore import QEvent
    from PySide6.QtGui import QHelpEvent
    from PySide6.QtWidgets import QApplication, QToolTip
    at = win.candidates.centre_of(0).toPoint()                # the tooltip the mouse asks for, over candidate 0
    QApplication.sendEvent(win.candidates, QHelpEvent(QEvent.Type.ToolTip, at, win.candidates.mapToGlobal(at)))
    assert QToolTip.text().startswith("candidate 0: outside the mover's travel: never chosen"), QToolTip.text()


def test_a_saved_light_out_of_travel_is_marked_and_said_once_in_the_log(qtbot: Any, make_window: Any, source: Any,
                                                                      short_mover: Any,
                                                                      caplog: pytest.LogCaptureFixture) -> None:
    """A reopened session's selection.json naming light 6 (out of travel) showed it as any selected light, and
    only Capture selected said so; now it is orange (numbered) in both views, its tooltip and the legend say
    Capture selected refuses it, and the log says it once (not again when the same session is shown again)."""
    from app.view3d import SELECTED, SELECTED_UNREACHABLE, UNREACHABLE
    _, mover = short_mover
    win = make_window(SimScanner(source), mover)
    wait_job(qtbot, win, "range", win.rig.range_scan)
    root = win.rig.session.root
    (root / "selection.json").write_text(json.dumps({"lights": [3, 6, 14], "excluded": []}))
    win.new_session()
    caplog.clear()
    assert open_wait(qtbot, win, root)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    assert win.selection.saved_unreachable() == [6]
    col = win.view.marker_colours()
    assert tuple(col[6]) == SELECTED_UNREACHABLE and tuple(col[3]) == tuple(col[14]) == SELECTED
    assert _pixel(win, 6) == SELECTED_UNREACHABLE and _pixel(win, 3) == SELECTED
    tip = win.candidates.tooltip_of(6)
    assert "selected (2 of 3)" in tip and "outside the mover's travel" in tip and "Capture selected refuses" in tip
    qtbot.waitUntil(lambda: "light(s) 6, which" in win.view.plotter.actors["legend"].GetText(0), timeout=TIMEOUT)
    said = [r.getMessage() for r in caplog.records if "outside the mover's travel" in r.getMessage()]
    assert said == ["the saved selection names light(s) 6 outside the mover's travel: Capture selected refuses "
                    "them; run the selection to choose lights the mover reaches"], said
    assert open_wait(qtbot, win, root)                       # the same session shown again: not said again
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    assert len([r for r in caplog.records if "outside the mover's travel" in r.getMessage()]) == 1
    wait_job(qtbot, win, "selection", win.selection_panel.run_button.click)    # a run replaces the saved selection
    assert win.selection.lights and not set(win.selection.lights) & SHORT_X and not win.selection.saved_unreachable()
    assert tuple(win.view.marker_colours()[6]) == UNREACHABLE
    qtbot.waitUntil(lambda: "orange" not in win.view.plotter.actors["legend"].GetText(0), timeout=TIMEOUT)
