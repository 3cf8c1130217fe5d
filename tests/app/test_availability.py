"""Every action and button against every state of the window: enabled exactly when it can run, else disabled with
a tooltip saying what it needs (Estimate, Residuals, Step and Run stayed enabled with no session and refused in one
line when pressed)."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PySide6.QtGui import QAction
from PySide6.QtWidgets import QPushButton

from app.availability import needs
from core.session import Session
from core.sim import simulate_session
from hardware.sim_devices import SimMover, SimScanner
from tests.app.conftest import range_only_duck
from tests.app.test_workflow import open_wait, wait_job

TIMEOUT = 60000
#: what can run in any state without a device or session job running
ALWAYS = {"connect", "new", "open"}
SESSION = {"save_as", "export", "step", "run", "recent"}     # (recent: the session opened is one)
DEVICES = {"home", "range", "move"}


def check(win: Any, state: str, enabled: set[str], seen: dict[str, tuple[bool, str]] | None = None) -> None:
    """Each action's QActions and buttons are enabled iff it is in ``enabled``; a disabled one's tooltip says why.

    ``seen`` : name -> (enabled, tooltip) recorded earlier (a job's state, taken while it ran).
    """
    from app.availability import needs
    targets = win.availability.targets
    assert set(targets) == set(needs(win)), "an action without widgets, or widgets without a rule"
    assert enabled <= set(targets), enabled - set(targets)
    now = seen or {name: (t.isEnabled(), t.toolTip()) for name, ts in targets.items() for t in ts[:1]}
    for name, ts in targets.items():
        on, tip = now[name]
        assert on == (name in enabled), f"{state}: {name} {'enabled' if on else 'disabled'} ({tip})"
        if not on:
            assert tip and tip[0].islower() and ("needs" in tip or "waits" in tip or "nothing" in tip), (name, tip)
        if seen is None:                      # every widget of the action agrees with the first
            assert all(t.isEnabled() == on and t.toolTip().startswith(tip if not on else "") for t in ts), name


def snapshot(win: Any) -> dict[str, tuple[bool, str]]:
    return {name: (ts[0].isEnabled(), ts[0].toolTip()) for name, ts in win.availability.targets.items()}


def test_every_action_and_button_of_the_window_has_a_rule(make_window: Any) -> None:
    """No menu entry or panel button escapes: each is governed, or can always run, or belongs to a job row."""
    win = make_window(None, None)
    governed = [t for ts in win.availability.targets.values() for t in ts]
    for name, action in win.actions.items():
        assert name == "screenshot" or any(action is t for t in governed), name
    rows = [win.scan.range_row, win.scan.capture_row, win.estimation_panel.row, win.estimation_panel.residuals_row]
    cancels = [r.cancel for r in rows]
    for panel in (win.devices, win.scan, win.selection_panel, win.estimation_panel):
        for b in panel.findChildren(QPushButton):
            assert any(b is t for t in governed) or any(b is c for c in cancels) or b is win.devices.refresh_button, \
                b.text()
    assert not any(c.isEnabled() for c in cancels)             # nothing runs
    assert isinstance(win.actions["estimate"], QAction) and not win.actions["estimate"].isEnabled()
    assert win.actions["estimate"].toolTip().startswith("needs a session")
    assert win.actions["screenshot"].isEnabled()


@pytest.mark.parametrize("devices", [False, True])
def test_no_session(make_window: Any, source: Any, devices: bool) -> None:
    win = make_window(*((SimScanner(source), SimMover(source.rig)) if devices else (None, None)))
    check(win, f"no session, devices {devices}", ALWAYS | (DEVICES if devices else set()))
    assert win.selection_panel.run_button.toolTip().startswith("needs a session: run a range scan or open one")
    if not devices:
        assert "scanner and the light mover connected" in win.scan.range_row.start.toolTip()


def test_a_range_without_textures_then_selected_lights(qtbot: Any, make_window: Any, source: Any,
                                                       tmp_path: Path) -> None:
    folder = range_only_duck(tmp_path / "s")
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    check(win, "range, no texture, no device", ALWAYS | SESSION)             # ground truth shown, no texture
    assert win.estimation_panel.row.start.toolTip().startswith("needs captured textures")
    assert win.estimation_panel.residuals_row.start.toolTip().startswith("needs captured textures")
    win.rig.set_scanner(SimScanner(source))
    win.rig.set_mover(SimMover(source.rig))
    check(win, "range, no selected light", ALWAYS | SESSION | DEVICES)
    assert win.scan.capture_row.start.toolTip().startswith("needs selected lights")
    wait_job(qtbot, win, "selection", win.selection_panel.run_button.click)
    check(win, "range, selected lights", ALWAYS | SESSION | DEVICES | {"capture"})
    # a device job running: every other device action waits for it (the session's copy does not); Esc cancels it
    seen: dict[str, Any] = {}
    win.jobs.running.connect(lambda k, on: seen.update(snapshot(win)) if (k, on) == ("home", True) else None)
    wait_job(qtbot, win, "home", win.devices.home_button.click)
    check(win, "homing", {"new", "open", "recent", "save_as", "export", "step", "run", "cancel"}, seen)
    assert seen["range"][1] == "waits for the home job to end (or cancel it)"
    check(win, "homed", ALWAYS | SESSION | DEVICES | {"capture"})


def test_textures_without_results_then_an_estimation_running(qtbot: Any, make_window: Any, tmp_path: Path) -> None:
    folder = tmp_path / "s"
    simulate_session(folder, "duck", size=(64, 32), lights=[2, 3, 26, 27, 14, 44], interreflection=False)
    shutil.rmtree(folder / "ground_truth")
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)        # the textured model's job too
    check(win, "textures, no maps", ALWAYS | SESSION | {"estimate"})
    assert win.estimation_panel.residuals_row.start.toolTip().startswith("needs parameter maps")
    seen: dict[str, Any] = {}
    win.jobs.running.connect(lambda k, on: seen.update(snapshot(win)) if (k, on) == ("estimate", True) else None)
    wait_job(qtbot, win, "estimate", win.estimation_panel.row.start.click, timeout=TIMEOUT)
    check(win, "estimating", ALWAYS | {"recent", "export", "step", "run", "cancel", "cancel_estimate"}, seen)
    assert seen["save_as"][1] == "waits for the estimate job to end (or cancel it)"
    qtbot.waitUntil(lambda: not win.jobs.busy() and bool(win.estimation.maps), timeout=TIMEOUT)
    check(win, "estimated", ALWAYS | SESSION | {"estimate", "residuals"})      # one results folder: no difference


def test_stale_results(qtbot: Any, make_window: Any, prov_duck: Path) -> None:
    s = Session.open(prov_duck)
    s.add_texture(27, s.texture(27) * np.float32(1.02))
    win = make_window(None, None)
    assert open_wait(qtbot, win, prov_duck)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    assert win.estimation.notice                            # stale, still shown: its residuals can be computed
    two = {"difference"} if len(win.estimation.folders()) > 1 else set()
    check(win, "stale maps", ALWAYS | SESSION | {"estimate", "residuals"} | two)


def test_an_interrupted_capture_offers_resume_only(qtbot: Any, make_window: Any, source: Any) -> None:
    win = make_window(SimScanner(source, faults="disconnect@3.10"), SimMover(source.rig))
    wait_job(qtbot, win, "range", win.scan.range_row.start.click)
    wait_job(qtbot, win, "capture", lambda: win.rig.capture([5, 27]))
    assert win.rig.session.lights == [5]
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    check(win, "capture interrupted", ALWAYS | SESSION | DEVICES | {"resume", "estimate"})


def test_the_light_moves_and_the_devices_home_while_a_selection_or_an_estimation_runs(
        qtbot: Any, make_window: Any, source: Any, tmp_path: Path) -> None:
    """Home, Move and Save as were greyed while any job ran, a selection's or an estimation's CPU work too (and
    for seconds after every open, while the pixel inspector classified).  A homing or a light move touches no
    file: they wait for the device jobs only.  Save as waits for what writes the session (an estimation publishes
    its results mid-copy) or what the copy's opening would stop (a selection); not for a homing or a move."""
    folder = tmp_path / "s"
    simulate_session(folder, "duck", size=(64, 32), lights=[2, 3, 26, 27, 14, 44], interreflection=False)
    win = make_window(SimScanner(source), SimMover(source.rig, rate_mm_s=2000.0), pace_s=0.05)
    inspecting: dict[str, Any] = {}      # the actions as the inspector's job starts (it may end before a poll)
    win.jobs.running.connect(lambda k, on: inspecting.update(needs(win)) if (k, on) == ("inspect", True) else None)
    assert open_wait(qtbot, win, folder)
    qtbot.waitUntil(lambda: bool(inspecting), timeout=TIMEOUT)
    assert all(inspecting[k] == "" for k in ("home", "range", "move", "save_as")), inspecting   # it only reads
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    # homing: a copy may be made meanwhile (it writes no file)
    seen: dict[str, Any] = {}
    win.jobs.running.connect(lambda k, on: seen.update(snapshot(win)) if (k, on) == ("home", True) else None)
    wait_job(qtbot, win, "home", win.devices.home_button.click)
    assert seen["save_as"][0] and not seen["move"][0] and not seen["range"][0]
    dlg = win.export_dialog()                                      # the simulation's ground truth exports
    qtbot.addWidget(dlg)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    assert dlg.export_button.isEnabled()
    for kind, start in (("selection", win.selection_panel.run_button.click),
                        ("estimate", win.estimation_panel.row.start.click)):
        start()
        assert win.jobs.busy(kind) or win.jobs.busy("predict")
        now = snapshot(win)
        assert now["home"][0] and now["move"][0], (kind, now)
        for name in ("range", "capture", "save_as"):
            assert not now[name][0] and now[name][1].startswith("waits for the"), (kind, name, now[name])
        light = 27 if kind == "selection" else 3
        wait_job(qtbot, win, "move", lambda light=light: win.rig.move_to(light))
        assert win.rig.light == light and (win.jobs.busy(kind) or win.jobs.busy("predict")), \
            (kind, [p.message for p in win.notifier.history])
        assert snapshot(win)["save_as"][0] is False                 # the job still runs
        if kind == "estimate":         # it publishes results/ as it ends: an export meanwhile could mix old and new
            assert not dlg.export_button.isEnabled() and dlg.export_button.toolTip().startswith("waits for the")
            dlg.export()                                            # as a script would: refused in one line
            assert dlg.log.toPlainText().splitlines()[-1].startswith("error: an estimation is running")
            assert not win.jobs.busy("export")
        qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
        if kind == "selection":                  # it ran to its end; its lights are not captured: estimate them all
            assert (folder / "selection.json").is_file() and len(win.selection.lights) > 1
            (folder / "selection.json").unlink()
    assert not [p.message for p in win.notifier.history], [p.message for p in win.notifier.history]
    assert (folder / "results" / "estimation.json").is_file()
    assert dlg.export_button.isEnabled() and dlg.export_button.toolTip() == ""
