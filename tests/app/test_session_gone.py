"""A session folder removed or renamed outside the window while open: one message naming it, and no folder of
the old name written again (a capture re-created it with a new range scan and one texture, a selection's end wrote
selection.json into it, each without a word)."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest

from core.estimation import estimate_job
from core.progress import run
from core.session import Session
from core.sim import simulate_session
from hardware.sim_devices import SimMover, SimScanner
from tests.app.conftest import range_only_duck
from tests.app.test_workflow import open_wait, wait_job

TIMEOUT = 30000


def gone_once(win: Any, folder: Path, doing: str) -> None:
    said = [p.message for p in win.notifier.history if not p.cancelled]
    assert len(said) == 1 and said[0].startswith(f"{folder}: the session folder is gone") and doing in said[0], said
    assert not folder.exists()                                        # not written again


@pytest.mark.parametrize("how", ["removed", "renamed"])
def test_a_selection_run_on_a_session_gone_is_shown_and_not_written(qtbot: Any, make_window: Any, tmp_path: Path,
                                                                   how: str) -> None:
    a = range_only_duck(tmp_path / "a")
    win = make_window(None, None)
    assert open_wait(qtbot, win, a)
    shutil.rmtree(a) if how == "removed" else a.rename(tmp_path / "b")
    wait_job(qtbot, win, "selection", win.selection_panel.run_button.click)
    gone_once(win, a, "the selection is shown, not written")
    assert win.selection.lights and win.selection_panel.result.text()     # the run's result stays shown
    if how == "renamed":
        assert not (tmp_path / "b" / "selection.json").exists()          # nor written where it went


def test_a_capture_into_a_session_gone_is_refused(qtbot: Any, make_window: Any, source: Any) -> None:
    win = make_window(SimScanner(source), SimMover(source.rig))
    wait_job(qtbot, win, "range", win.rig.range_scan)
    root = win.rig.session.root
    shutil.rmtree(root)
    win.rig.capture([5])
    assert not win.jobs.busy("capture")
    gone_once(win, root, "the capture is not started")


def test_an_estimation_of_a_session_gone_is_refused(qtbot: Any, make_window: Any, tmp_path: Path) -> None:
    a = tmp_path / "a"
    simulate_session(a, "duck", size=(64, 32), lights=[2, 3, 26, 27, 14, 44], interreflection=False)
    win = make_window(None, None)
    assert open_wait(qtbot, win, a)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    shutil.rmtree(a)
    win.estimation_panel.row.start.click()
    assert not win.jobs.busy("estimate")                    # it had read on: two messages, the textures', the maps'
    gone_once(win, a, "the estimation is not started")


@pytest.mark.parametrize("how", ["removed", "renamed"])
def test_residuals_of_a_session_gone_are_refused(qtbot: Any, make_window: Any, tmp_path: Path, how: str) -> None:
    a = tmp_path / "a"
    simulate_session(a, "duck", size=(64, 32), lights=[2, 3, 26, 27, 14, 44], interreflection=False)
    run(estimate_job(Session.open(a), "radiosity"))
    win = make_window(None, None)
    assert open_wait(qtbot, win, a)
    qtbot.waitUntil(lambda: not win.jobs.busy() and bool(win.estimation.maps), timeout=TIMEOUT)
    shutil.rmtree(a) if how == "removed" else a.rename(tmp_path / "b")
    assert not win.estimation.compute_residuals()
    assert not win.jobs.busy("residuals")
    gone_once(win, a, "the residuals are not written")
    if how == "renamed":
        assert not (tmp_path / "b" / "results" / "residuals").exists()     # nor written where it went


@pytest.mark.parametrize("how", ["removed", "renamed"])
def test_save_as_of_a_session_gone_is_refused(qtbot: Any, make_window: Any, tmp_path: Path, how: str) -> None:
    a = range_only_duck(tmp_path / "a")
    win = make_window(None, None)
    assert open_wait(qtbot, win, a)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    shutil.rmtree(a) if how == "removed" else a.rename(tmp_path / "b")
    assert not win.rig.save_as(tmp_path / "copy")
    assert not win.jobs.busy("save_as")
    gone_once(win, a, "no copy is made")
    assert not (tmp_path / "copy").exists()                          # not an empty folder opened as a session
    assert win.rig.session.root == a                                 # the window still names where it was
