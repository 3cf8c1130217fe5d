"""The window and results that rest on other inputs: maps copied from another session of the same size are said
once and neither shown, relit nor exported (estimating again still works); stale maps are shown with a notice."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np

from core.session import Session
from tests.app.test_bad_sessions import messages
from tests.app.test_workflow import open_wait, wait_job

TIMEOUT = 60000


def test_maps_copied_from_another_session_are_said_once_and_not_shown_relit_or_exported(
        qtbot: Any, make_window: Any, prov_pair: tuple[Path, Path], tmp_path: Path) -> None:
    folder = Path(shutil.copytree(prov_pair[1], tmp_path / "sphere"))
    shutil.copytree(prov_pair[0] / "results", folder / "results")
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    summary = folder / "results" / "estimation.json"
    assert len(messages(win)) == 1 and messages(win)[0].startswith(f"{summary}: these maps are of other geometry")
    assert win.estimation.maps == {} and win.relight.mode != "relit" and win.relight.model.live is None
    dlg = win.export_dialog()
    qtbot.addWidget(dlg)
    dlg.set_format("glb")
    dlg.folder.setText(str(tmp_path / "out"))
    qtbot.waitUntil(lambda: dlg.check is not None and not win.jobs.busy("export_check"), timeout=TIMEOUT)
    assert dlg.notice.isVisible() and dlg.notice.text().startswith(f"{summary}: these maps are of other geometry")
    assert not dlg.export_button.isEnabled()                        # said before, not offered
    wait_job(qtbot, win, "export", dlg.export)                      # and refused by the export itself
    errors = [ln for ln in dlg.log.toPlainText().splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and str(summary) in errors[0] and not list(tmp_path.glob("out/**/*.*"))
    with qtbot.waitSignal(win.estimation.finished, timeout=TIMEOUT):
        win.estimation.run("conventional", "results")               # the estimate action still works
    qtbot.waitUntil(lambda: not win.jobs.busy() and bool(win.estimation.maps), timeout=TIMEOUT)
    qtbot.waitUntil(lambda: win.relight.mode == "relit" and not win.jobs.busy(), timeout=TIMEOUT)
    assert len(messages(win)) == 1, messages(win)


def test_stale_maps_are_shown_with_a_notice_in_the_estimation_panel(qtbot: Any, make_window: Any,
                                                                   prov_duck: Path) -> None:
    folder = prov_duck
    s = Session.open(folder)
    s.add_texture(27, s.texture(27) * np.float32(1.02))
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    assert "albedo" in win.estimation.maps and not messages(win)
    notice = win.estimation_panel.notice
    assert notice.isVisible() and "light 27 re-captured" in notice.text()
    assert win.relight.mode == "relit"                                # stale maps still fit the geometry


def test_the_export_dialog_says_the_maps_are_stale_and_still_exports_them(qtbot: Any, make_window: Any,
                                                                        prov_duck: Path, tmp_path: Path) -> None:
    s = Session.open(prov_duck)
    win = make_window(None, None)
    assert open_wait(qtbot, win, prov_duck)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    dlg = win.export_dialog()
    qtbot.addWidget(dlg)
    qtbot.waitUntil(lambda: dlg.check is not None and not win.jobs.busy("export_check"), timeout=TIMEOUT)
    assert dlg.check.state == "current" and not dlg.notice.isVisible()
    s.add_texture(27, s.texture(27) * np.float32(1.02))               # re-captured while the dialog is open
    dlg.check_maps()
    qtbot.waitUntil(lambda: dlg.check is not None and not win.jobs.busy("export_check"), timeout=TIMEOUT)
    assert dlg.check.stale and dlg.notice.isVisible() and "light 27 re-captured" in dlg.notice.text()
    assert dlg.export_button.isEnabled()                            # stale maps still fit the geometry
    dlg.set_format("ply")
    dlg.folder.setText(str(tmp_path / "out"))
    wait_job(qtbot, win, "export", dlg.export_button.click)
    assert dlg.files and all(f.is_file() for f in dlg.files), dlg.log.toPlainText()
