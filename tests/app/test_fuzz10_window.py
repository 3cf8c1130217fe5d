"""fuzz10: bad input through the window: the export dialog's folder and name, a broken session opened over a
good one, the results folder gone while shown; one message each, no exception out of a slot, no lost file."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from core.session import Session
from tests.app.test_relight_view import estimated  # noqa: F401  (module fixture: an estimated duck)
from tests.app.test_workflow import open_wait, wait_job

TIMEOUT = 60000


def _dialog(qtbot: Any, win: Any, fmt: str, folder: Path, name: str = "duck") -> Any:
    dlg = win.export_dialog()
    qtbot.addWidget(dlg)
    dlg.set_format(fmt)
    dlg.folder.setText(str(folder))
    dlg.name.setText(name)
    return dlg


def _errors(dlg: Any) -> list[str]:
    return [ln for ln in dlg.log.toPlainText().splitlines() if ln.startswith("error:")]


@pytest.mark.parametrize("case", ["file as folder", "under a file", "target is a folder", "missing folder"])
def test_the_export_dialog_into_a_bad_place_is_one_error(qtbot: Any, make_window: Any, tmp_path: Path,
                                                        estimated: Session, case: str) -> None:  # noqa: F811
    win = make_window()
    assert open_wait(qtbot, win, estimated.root)
    mine = tmp_path / "notes.txt"
    mine.write_text("mine\n")
    folder = {"file as folder": mine, "under a file": mine / "sub", "target is a folder": tmp_path / "out",
              "missing folder": tmp_path / "new" / "deeper"}[case]
    if case == "target is a folder":
        (folder / "duck.glb").mkdir(parents=True)
    dlg = _dialog(qtbot, win, "glb", folder)
    dlg.confirm_replace = lambda files: True
    if case == "missing folder":
        wait_job(qtbot, win, "export", dlg.export_button.click)
        assert (folder / "duck.glb").is_file(), dlg.log.toPlainText()
        return
    dlg.export_button.click()
    qtbot.waitUntil(lambda: not win.jobs.busy("export"), timeout=TIMEOUT)
    assert len(_errors(dlg)) == 1, dlg.log.toPlainText()
    assert mine.read_text() == "mine\n" and dlg.export_button.isEnabled()


@pytest.mark.parametrize("name, written", [("duck.glb", "duck.glb"), ("Duck.GLB", "Duck.glb")])
def test_a_name_typed_with_its_extension_is_not_doubled(qtbot: Any, make_window: Any, tmp_path: Path,
                                                        estimated: Session, name: str, written: str) -> None:  # noqa: F811
    """'duck.glb' typed as the name of a glb export wrote duck.glb.glb."""
    win = make_window()
    assert open_wait(qtbot, win, estimated.root)
    dlg = _dialog(qtbot, win, "glb", tmp_path / "o", name)
    wait_job(qtbot, win, "export", dlg.export_button.click)
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == [written]


@pytest.mark.parametrize("name, says", [(".", "hidden file"), ("..", "hidden file"), (".duck", "hidden file"),
                                        ("du\x00ck", "control character"), ("du\nck", "control character")])
def test_a_hidden_or_control_character_name_is_one_error(qtbot: Any, make_window: Any, tmp_path: Path,
                                                         estimated: Session, name: str, says: str) -> None:  # noqa: F811
    """'.' and '..' exported hidden files '..glb' and '...glb'; a NUL pasted into the name ended the worker in
    "Unexpected error (ValueError: embedded null byte)", a traceback in the log."""
    win = make_window()
    assert open_wait(qtbot, win, estimated.root)
    dlg = _dialog(qtbot, win, "glb", tmp_path / "o", name)
    dlg.export_button.click()
    qtbot.waitUntil(lambda: not win.jobs.busy("export"), timeout=TIMEOUT)
    assert len(_errors(dlg)) == 1 and says in _errors(dlg)[0], dlg.log.toPlainText()
    assert "Unexpected" not in dlg.log.toPlainText() and not (tmp_path / "o").exists()
    assert dlg.export_button.isEnabled()


# ------------------------------------------------------------------ broken sessions opened over a good one
@pytest.fixture(scope="module")
def simulated(tmp_path_factory: Any) -> Path:
    """A 64 x 32 duck with two textures (built once; tests copy it)."""
    from core.sim import simulate_session
    folder = tmp_path_factory.mktemp("fuzz10") / "duck"
    simulate_session(folder, "duck", size=(64, 32), lights=[2, 27], interreflection=False)
    return folder


def _light_at(position: list[float]) -> Any:
    def change(m: dict[str, Any]) -> None:
        m["rig"]["lights_head_mm"][2] = position
    return change


def _truncate(m: dict[str, Any]) -> None:
    raise ValueError("truncated")        # stands for a session.json cut short (written below)


@pytest.mark.parametrize("change, says", [
    (_light_at([0.0, 0.0, 0.0]), "at or inside the object"),
    (_light_at([1e300, 0.0, 0.0]), "100 m"),
    (_truncate, "not valid JSON"),
])
def test_a_broken_session_is_one_message_and_the_previous_one_stays(qtbot: Any, make_window: Any, simulated: Path,
                                                                   tmp_path: Path, change: Any, says: str) -> None:
    """The rig refusals of this round (a light at the axis, 1e300 mm away) and a cut manifest, opened over a good
    session: one message naming session.json, and the good session stays open and usable."""
    from tests.app.test_bad_sessions import messages, one_step
    good = Path(shutil.copytree(simulated, tmp_path / "good"))
    bad = Path(shutil.copytree(simulated, tmp_path / "bad"))
    manifest = bad / "session.json"
    m = json.loads(manifest.read_text())
    try:
        change(m)
        manifest.write_text(json.dumps(m))
    except ValueError:
        manifest.write_text(manifest.read_text()[:200])
    before = manifest.read_bytes()
    win = make_window(None, None)
    assert open_wait(qtbot, win, good)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    assert not open_wait(qtbot, win, bad)
    qtbot.waitUntil(lambda: bool(messages(win)), timeout=TIMEOUT)
    assert len(messages(win)) == 1 and str(manifest) in messages(win)[0] and says in messages(win)[0], messages(win)
    assert win.rig.session.root == good and win.selection.session.root == good
    assert manifest.read_bytes() == before
    one_step(qtbot, win)
    assert len(messages(win)) == 1


# ------------------------------------------------------------------ the results folder gone while shown
@pytest.mark.parametrize("how", ["removed", "a file"])
def test_results_that_vanish_while_shown_are_one_message(qtbot: Any, make_window: Any, tmp_path: Path,
                                                         estimated: Session, how: str) -> None:  # noqa: F811
    from tests.app.test_bad_sessions import messages
    folder = Path(shutil.copytree(estimated.root, tmp_path / "s"))
    win = make_window()
    assert open_wait(qtbot, win, folder)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    assert win.estimation.maps
    shutil.rmtree(folder / "results")
    if how == "a file":
        (folder / "results").write_text("not a folder\n")
    win.estimation.compute_residuals()              # the maps are still shown: the worker finds them gone
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    print(messages(win))
    assert len(messages(win)) == 1 and str(folder / "results") in messages(win)[0], messages(win)
    win.estimation.show_folder("results")
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    win.relight.set_results(None)
    win.relight.set_results("results")
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    qtbot.wait(200)
    print(messages(win))
    assert 1 <= len(messages(win)) <= 3 and all("Unexpected" not in m for m in messages(win)), messages(win)
    assert win.rig.session.root == folder


# ------------------------------------------------------------------ a serial port that vanishes
@pytest.mark.parametrize("device", ["mover", "scanner"])
def test_a_serial_device_whose_port_vanishes_is_one_message(qtbot: Any, make_window: Any, source: Any,
                                                            device: str) -> None:
    """The emulator behind a connected port stops (its pty closed, as an unplugged adapter): the next action is
    one message, within the drivers' time-outs, and the window still answers."""
    from hardware.grbl_emulator import GrblEmulator
    from hardware.scanner_emulator import ScannerEmulator
    from tests.app.test_bad_sessions import messages
    emu = (GrblEmulator.for_rig(rate_mm_s=20000.0, homing_s=0.05, boot_s=0.005) if device == "mover"
           else ScannerEmulator(source, column_period_s=0.001, homing_s=0.02))
    emu.start()
    win = make_window(None, None)
    connect = win.rig.connect_mover if device == "mover" else win.rig.connect_scanner
    assert connect(f"serial:{emu.port}"), messages(win)
    assert win.rig.connect_scanner("sim") if device == "mover" else win.rig.connect_mover("sim")
    emu.close()
    action = win.rig.home if device == "mover" else win.rig.range_scan
    action()
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    qtbot.waitUntil(lambda: bool(messages(win)), timeout=TIMEOUT)
    print(messages(win))
    assert len(messages(win)) == 1 and "Unexpected" not in messages(win)[0], messages(win)
    assert emu.port in messages(win)[0] or "port" in messages(win)[0], messages(win)
    win.rig.connect_mover("sim") if device == "mover" else win.rig.connect_scanner("sim")
    assert len(messages(win)) == 1


# ------------------------------------------------------------------ typed light positions
def test_typed_light_positions_nan_huge_empty_or_inside_the_object(qtbot: Any, make_window: Any,
                                                                   estimated: Session) -> None:  # noqa: F811
    """The relight panel's X, Y, Z boxes take no NaN, 1e300 or empty text (the light stays, no message); a light
    typed inside the object was shaded dark without a word ('reflectscan render' refuses it): one message now,
    and the light stays where it was."""
    import numpy as np
    from PySide6.QtCore import Qt

    from tests.app.test_bad_sessions import messages
    from tests.app.test_relight_view import wait_ready
    win = make_window()
    assert open_wait(qtbot, win, estimated.root)
    wait_ready(qtbot, win)
    c, panel = win.relight, win.relight_panel
    assert c.mode == "relit"
    before = c.light.copy()
    for text in ("nan", "1e300", "", "inf"):
        box = panel.xyz[0]
        box.lineEdit().selectAll()
        qtbot.keyClicks(box.lineEdit(), text)
        qtbot.keyClick(box.lineEdit(), Qt.Key.Key_Return)
        box.clearFocus()
        qtbot.wait(50)
        assert np.all(np.isfinite(c.light)) and np.abs(c.light).max() < 1e4, text
    wait_ready(qtbot, win)
    assert not messages(win), messages(win)
    before = c.light.copy()
    c.set_light_relative((0.0, 0.0, 0.0))              # the object centre
    assert len(messages(win)) == 1 and "inside the object" in messages(win)[0], messages(win)
    assert "light at 0.0, 0.0, 0.0 mm" in messages(win)[0], messages(win)     # as typed, not "[0.0, 0.0, 0.0]"
    np.testing.assert_allclose(c.light, before)
    np.testing.assert_allclose([s.value() for s in panel.xyz], np.round(before - c.centre(), 1), atol=0.051)
    c.set_light_relative((0.0, 0.0, 200.0))            # outside again: taken
    np.testing.assert_allclose(c.light, c.centre() + [0.0, 0.0, 200.0])
    assert len(messages(win)) == 1


def test_a_drag_ending_inside_the_object_puts_the_light_back_where_the_drag_began(
        qtbot: Any, make_window: Any, estimated: Session) -> None:  # noqa: F811
    """A drag may pass through the object; one ending inside it was refused but left the light at the last
    position dragged through (inside or on the way), shaded so.  It goes back to where the drag began now."""
    import numpy as np

    from tests.app.test_bad_sessions import messages
    from tests.app.test_relight_view import wait_ready
    win = make_window()
    assert open_wait(qtbot, win, estimated.root)
    wait_ready(qtbot, win)
    c = win.relight
    c.set_light_relative((0.0, 0.0, 200.0))
    start = c.light.copy()
    for z in (120.0, 60.0, 20.0, 0.0):                 # dragged towards the centre, not final
        c.set_light(c.centre() + [0.0, 0.0, z], final=False)
    assert not messages(win)
    np.testing.assert_allclose(c.light, c.centre())
    c.set_light(c.centre(), final=True)                # released inside
    assert len(messages(win)) == 1 and "inside the object" in messages(win)[0], messages(win)
    np.testing.assert_allclose(c.light, start)
    wait_ready(qtbot, win)
    np.testing.assert_allclose([s.value() for s in win.relight_panel.xyz], [0.0, 0.0, 200.0], atol=0.051)


def test_typing_x_y_z_one_box_at_a_time_may_cross_the_object(qtbot: Any, make_window: Any,
                                                              estimated: Session) -> None:  # noqa: F811
    """Going from (0, 0, 200) to (200, 0, 0) by typing Z first passes (0, 0, 0), inside: that was refused and
    the Z box reset to 200, so the light could not get there in that order.  The boxes keep what was typed now
    (one message), the light stays, and typing X then moves it."""
    import numpy as np
    from PySide6.QtCore import Qt

    from tests.app.test_bad_sessions import messages
    from tests.app.test_relight_view import wait_ready
    win = make_window()
    assert open_wait(qtbot, win, estimated.root)
    wait_ready(qtbot, win)
    c, panel = win.relight, win.relight_panel
    c.set_light_relative((0.0, 0.0, 200.0))
    before = c.light.copy()

    def type_into(box: Any, text: str) -> None:
        box.lineEdit().selectAll()
        qtbot.keyClicks(box.lineEdit(), text)
        qtbot.keyClick(box.lineEdit(), Qt.Key.Key_Return)
        qtbot.wait(50)

    type_into(panel.xyz[2], "0")
    assert len(messages(win)) == 1 and "inside the object" in messages(win)[0], messages(win)
    np.testing.assert_allclose(c.light, before)
    assert panel.xyz[2].value() == 0.0                 # kept as typed
    type_into(panel.xyz[0], "200")
    np.testing.assert_allclose(c.light, c.centre() + [200.0, 0.0, 0.0])
    assert len(messages(win)) == 1
