"""An operator's unhappy paths: closing the window while a capture runs, maps with holes under the movable light,
the main flow by keyboard alone."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np
from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import QApplication, QMessageBox

from core.estimation import estimate_job
from core.progress import run
from core.session import Session, images
from core.sim import simulate_session
from hardware.sim_devices import SimMover, SimScanner
from tests.app.test_relight_view import shown, wait_ready
from tests.app.test_workflow import open_wait, wait_job

TIMEOUT = 30000


def capturing(qtbot: Any, make_window: Any, source: Any) -> tuple[Any, Path]:
    """A window capturing three lights (slowly: 3 x 1.3 s), its first revolution under way; and the session."""
    win = make_window(SimScanner(source, column_period_s=0.02), SimMover(source.rig))
    wait_job(qtbot, win, "range", win.rig.range_scan)
    with qtbot.waitSignal(win.jobs.progress, timeout=TIMEOUT, check_params_cb=lambda k, *_: k == "capture"):
        win.rig.capture([5, 27, 30])
    return win, win.rig.session.root


def test_closing_during_a_capture_asks_and_keep_running_keeps_it(qtbot: Any, make_window: Any, source: Any) -> None:
    """A close (a stray Ctrl+Q) cancelled a running capture unasked; it asks, and "Keep it running" keeps it."""
    win, root = capturing(qtbot, make_window, source)
    asked: list[list[str]] = []
    win.confirm_close = lambda kinds: asked.append(kinds) or False
    win.close()
    assert asked == [["capture"]] and win.isVisible() and win.jobs.busy("capture") and not win.jobs.closed
    asked.clear()
    win.confirm_close = lambda kinds: asked.append(kinds) or True
    win.close()
    assert asked == [["capture"]] and not win.isVisible()
    assert not [t.name for t in threading.enumerate() if t.name.startswith("job-") and t.is_alive()]
    s = Session.open(root)                                 # a valid folder: what was completed, nothing half
    assert set(s.lights) <= {5, 27, 30} and len(s.lights) < 3
    assert not [p.name for p in root.rglob("*") if p.name.startswith(".")]


def test_the_close_question_names_the_job_and_what_stays(qtbot: Any, make_window: Any, source: Any) -> None:
    win, _root = capturing(qtbot, make_window, source)
    del win.confirm_close                                  # the window's own question (the fixture's says yes)
    seen: list[str] = []

    def answer() -> None:
        box = QApplication.activeModalWidget()
        if not isinstance(box, QMessageBox):
            QTimer.singleShot(50, answer)
            return
        seen.append(box.text())
        next(b for b in box.buttons() if b.text() == "Keep it running").click()

    QTimer.singleShot(50, answer)
    win.close()
    assert seen == ["Closing the window cancels the capture job: the textures captured so far are kept."]
    assert win.isVisible() and win.jobs.busy("capture")
    win.confirm_close = lambda kinds: True


def test_maps_with_nan_holes_relight_and_move(qtbot: Any, make_window: Any, tmp_path: Path) -> None:
    """Results whose maps are NaN in places (a folder written by hand or another tool): the relit model shows,
    follows the light and solves its interreflection without a message or a NaN colour."""
    s = simulate_session(tmp_path / "duck", "duck", size=(64, 32), lights=[2, 3, 26, 27, 14], interreflection=False)
    run(estimate_job(s, "conventional", "results"))
    for name, channels, rows in (("albedo", ("R", "G", "B"), slice(5, 20)), ("specular", ("R", "G", "B"), slice(5, 20)),
                                 ("roughness", ("Y",), slice(0, 10))):
        path = s.root / "results" / f"{name}.exr"
        img = np.array(images.read_channels(path, channels), dtype=np.float32)
        img[rows, 10:40] = np.nan
        images.write_exr(path, img, channels)
    win = make_window()
    assert open_wait(qtbot, win, s.root)
    wait_ready(qtbot, win)
    assert win.relight.mode == "relit" and not win.notifier.history
    before = shown(win).copy()
    win.relight_panel.presets["left"].click()
    wait_ready(qtbot, win)
    win.relight_panel.interreflection.setChecked(True)
    wait_ready(qtbot, win)
    after = shown(win)
    assert after.dtype == np.uint8 and after.shape == before.shape and not np.array_equal(after, before)
    assert not win.notifier.history


def test_the_main_flow_by_keyboard_alone(qtbot: Any, make_window: Any, source: Any) -> None:
    """Range scan (Ctrl+R), selection (F5), capture (Ctrl+Shift+C), estimate (Ctrl+E) and its cancel (Esc),
    with the focus where the window puts it (the 3-D view)."""
    win = make_window(SimScanner(source), SimMover(source.rig))
    win.activateWindow()                                    # shortcuts reach the active window only
    qtbot.waitUntil(lambda: QApplication.activeWindow() is win, timeout=TIMEOUT)
    ctrl, shift = Qt.KeyboardModifier.ControlModifier, Qt.KeyboardModifier.ShiftModifier

    def key(kind: str, k: Qt.Key, mods: Any = Qt.KeyboardModifier.NoModifier, *, ended: bool = True) -> None:
        qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)     # as an operator waits for the bar
        with qtbot.waitSignal(win.jobs.running, timeout=60000,
                              check_params_cb=lambda kd, on: kd == kind and on != ended):
            qtbot.keyClick(win.focusWidget() or win, k, mods)

    key("range", Qt.Key.Key_R, ctrl)
    key("selection", Qt.Key.Key_F5)
    assert win.selection.lights
    key("capture", Qt.Key.Key_C, ctrl | shift)
    assert win.rig.session.lights == sorted(win.selection.lights)
    key("estimate", Qt.Key.Key_E, ctrl, ended=False)
    with qtbot.waitSignal(win.jobs.running, timeout=60000, check_params_cb=lambda kd, on: kd == "estimate" and not on):
        qtbot.keyClick(win.focusWidget() or win, Qt.Key.Key_Escape)
    assert [p.message for p in win.notifier.history] == ["Cancelled: stopped by the operator"]


def test_a_second_estimation_while_one_runs_is_refused_once(qtbot: Any, make_window: Any, tmp_path: Path) -> None:
    """Its button and Ctrl+E are greyed while one runs; asked anyway (a script), one line, the first runs on."""
    folder = tmp_path / "duck"
    simulate_session(folder, "duck", size=(64, 32), lights=[2, 3, 26, 27, 14, 44], interreflection=False)
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    second: list[bool] = []

    def again(kind: str, on: bool) -> None:
        if (kind, on) == ("estimate", True) and not second:
            assert not win.estimation_panel.row.start.isEnabled() and not win.actions["estimate"].isEnabled()
            second.append(win.estimation.run("conventional", "other"))

    win.jobs.running.connect(again)
    wait_job(qtbot, win, "estimate", win.estimation_panel.row.start.click)
    assert second == [False]
    said = [p.message for p in win.notifier.history]
    assert said == ["cannot estimate now: the estimate job is running"], said
    assert (folder / "results" / "albedo.exr").is_file() and not (folder / "other").exists()
