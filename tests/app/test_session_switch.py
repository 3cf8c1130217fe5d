"""Opening another session after a selection: the views start over (nothing of the last session stays)."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest

from tests.app.conftest import range_only_duck
from tests.app.test_workflow import open_wait, wait_job


def test_another_session_clears_the_coverage_result_and_exclusions(qtbot: Any, make_window: Any,
                                                                  tmp_path: Path) -> None:
    a = range_only_duck(tmp_path / "a")
    b = tmp_path / "b"
    shutil.copytree(a, b)                                      # no selection.json: nothing to carry over
    win = make_window(None, None)
    assert open_wait(qtbot, win, a)
    win.selection.toggle_excluded(24)
    wait_job(qtbot, win, "selection", win.selection_panel.run_button.click)
    assert win.selection.lights and win.selection_panel.result.text()
    assert not win.coverage.diffuse_map.pixmap().isNull() and win.coverage.diffuse_curve.selected
    assert open_wait(qtbot, win, b)
    # the last session's result line, coverage maps and curves had stayed, and its exclusion too
    assert win.selection.lights == [] and win.selection_panel.result.text() == ""
    assert win.selection_panel.bar.value() == -1                 # reset: not the last session's 'shadows: 100 %'
    assert win.coverage.diffuse_map.pixmap().isNull() and win.coverage.specular_map.pixmap().isNull()
    assert win.coverage.diffuse_curve.selected == [] and win.coverage.specular_curve.reference == []
    assert win.coverage.caption.text() == "run the selection to see the coverage"
    assert win.selection.excluded == set()
    assert win.scan.session_label.text() == f"{b}\n64 x 32, no texture captured yet"     # was 'textures of lights []'
    import os
    os.environ["HOME"], home = str(tmp_path), os.environ.get("HOME", "")
    try:
        win.scan.show_session(win.rig.session)
        assert win.scan.session_label.text().startswith("~/b\n") and win.scan.session_label.toolTip() == str(b)
    finally:
        os.environ["HOME"] = home
    wait_job(qtbot, win, "selection", win.selection_panel.run_button.click)
    assert win.selection.lights and win.selection_panel.result.text().startswith(f"{len(win.selection.lights)} ")
    assert not win.notifier.history


def test_tab_goes_along_the_device_rows(make_window: Any) -> None:
    """Tab through the device panel follows its rows (it went scanner kind, mover kind, scanner port, ...)."""
    win = make_window(None, None)
    d = win.devices
    expect = [d.scanner_kind, d.scanner_port, d.connect_scanner_button, d.mover_kind, d.mover_port,
              d.connect_mover_button, d.refresh_button, d.home_button, d.move_light, d.move_button]
    seen: list[Any] = []
    w = d.scanner_kind
    for _ in range(200):
        owner = next((e for e in expect if w is e or e.isAncestorOf(w)), None)
        if owner is not None and owner not in seen:
            seen.append(owner)
        w = w.nextInFocusChain()
    assert seen == expect


def test_the_estimation_settings_of_the_last_run_come_back_at_the_next_start(qtbot: Any, make_window: Any,
                                                                          settings: Any) -> None:
    """The estimation panel started at the defaults at every start (the selection's thresholds came back)."""
    win = make_window(None, None)
    p = win.estimation_panel
    p.method.setCurrentText("radiosity")
    p.results.setText("radiosity_run")
    p.combine.setCurrentText("median")
    p.th1.setValue(24.0)
    p.th2.setValue(6.0)
    p.fit_below.setValue(12.0)
    p.normal_window.setValue(9)
    p.specular_passes.setValue(2)
    p.run()                                                   # no session: refused, the settings kept anyway
    assert win.notifier.history and "no session" in win.notifier.history[-1].message
    kept = p.saved()
    win.close()
    again = make_window(None, None).estimation_panel            # the same QSettings
    assert again.saved() == kept and kept["method"] == "radiosity" and kept["specular_passes"] == 2
    assert again.results.text() == "results"                    # a name is the session's, not kept across
    settings.setValue("estimation", "{not json")                 # a damaged entry: the defaults, no error
    third = make_window(None, None).estimation_panel
    assert third.method.currentText() == "refined" and third.specular_passes.value() == 1


def test_a_reopened_session_shows_its_saved_selection(qtbot: Any, make_window: Any, tmp_path: Path,
                                                       caplog: pytest.LogCaptureFixture) -> None:
    """A reopened session showed its exclusions but not the lights of its selection.json; now both, until a run.
    The lights are named as text there and in the log ("10 light(s) [7, 2, ...]" before round 15)."""
    a = range_only_duck(tmp_path / "a")
    b = Path(shutil.copytree(a, tmp_path / "b"))
    win = make_window(None, None)
    assert open_wait(qtbot, win, a)
    win.selection.toggle_excluded(24)
    wait_job(qtbot, win, "selection", win.selection_panel.run_button.click)
    chosen, line = win.selection.lights, win.selection_panel.result.text()
    assert chosen and (a / "selection.json").is_file()
    assert open_wait(qtbot, win, b)
    assert win.selection.lights == [] and win.selection_panel.result.text() == ""
    assert open_wait(qtbot, win, a)
    assert win.selection.excluded == {24} and win.selection.lights == chosen          # the lights were not shown
    shown = win.selection_panel.result.text()
    assert shown == "saved selection: " + line, (shown, line)                         # same numbers, said saved
    said = ", ".join(map(str, chosen))
    assert shown.startswith(f"saved selection: {len(chosen)} light(s) {said}: diffuse "), shown
    assert f"selected {len(chosen)} light(s) {said}; wrote " in caplog.text, caplog.text
    assert win.coverage.caption.text() == f"{shown}; run the selection to see its coverage"
    assert "needs the scanner" in win.scan.capture_row.start.toolTip()               # the lights are there
    with qtbot.waitSignal(win.selection.step, timeout=20000):                      # a run replaces them
        win.selection_panel.step_button.click()
    win.selection.stop()
    qtbot.waitUntil(lambda: not win.jobs.busy("selection"), timeout=20000)
    assert win.selection.saved is None and win.selection.lights == [st.light for st in win.selection.steps]
    assert len(win.selection.lights) == 1                     # (its first pick may be one the pruned run dropped)
    assert not win.selection_panel.result.text().startswith("saved")


def test_the_log_names_paths_under_the_home_folder_with_a_tilde(qtbot: Any, make_window: Any, tmp_path: Path,
                                                                monkeypatch: Any) -> None:
    """The log spelt every session path out whole (docs/images/window.png showed /tmp/pytest-.../sessions/...)
    while the scan panel wrote ~/...; it writes ~/ too (the handler's record and the file log keep the whole path)."""
    import logging
    monkeypatch.setenv("HOME", str(tmp_path / "op"))
    win = make_window(None, None)
    logging.getLogger("reflectscan.app").info("wrote %s and %s", tmp_path / "op" / "s" / "selection.json",
                                              tmp_path / "op2" / "x")
    qtbot.waitUntil(lambda: "wrote" in win.log_panel.toPlainText(), timeout=5000)
    line = win.log_panel.toPlainText().splitlines()[-1]
    assert line.endswith(f"wrote ~/s/selection.json and {tmp_path / 'op2' / 'x'}"), line
