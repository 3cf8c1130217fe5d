"""Bad session folders opened in the window, the cases tests/app/test_bad_sessions.py, test_session_gone.py and
test_fuzz10_window.py do not cover: range.exr missing, a texture cut short (its header, or its pixels), a
session.json of a newer version, a read-only folder, and a folder removed while its results are browsed and
exported.  Each is one message naming the file, the window stays usable, and no file is deleted or changed.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from core.session import Session
from tests.app.test_bad_sessions import copy, messages, one_step, simulated  # noqa: F401  (module fixture)
from tests.app.test_relight_view import estimated  # noqa: F401  (module fixture: an estimated duck)
from tests.app.test_workflow import open_wait, wait_job

TIMEOUT = 60000


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` by relative path, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def settle(qtbot: Any, win: Any) -> None:
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)


def refused_over_a_good_one(qtbot: Any, make_window: Any, good: Path, bad: Path, names: str, says: str) -> Any:
    """Open ``good``, then ``bad``: one message naming the file ``names`` with ``says``; ``good`` stays open."""
    before = snapshot(bad)
    win = make_window(None, None)
    assert open_wait(qtbot, win, good)
    settle(qtbot, win)
    assert not open_wait(qtbot, win, bad)
    settle(qtbot, win)
    said = messages(win)
    assert len(said) == 1 and names in said[0] and says in said[0], said
    assert win.rig.session.root == good and win.selection.session.root == good
    assert snapshot(bad) == before
    one_step(qtbot, win)
    assert len(messages(win)) == 1
    return win


def test_a_missing_range_is_one_message_naming_it(qtbot: Any, make_window: Any, simulated: Path,  # noqa: F811
                                                  tmp_path: Path) -> None:
    good, bad = copy(simulated, tmp_path, "good"), copy(simulated, tmp_path, "bad")
    (bad / "range.exr").unlink()
    refused_over_a_good_one(qtbot, make_window, good, bad, str(bad / "range.exr"), "missing")


def test_a_session_json_of_a_newer_version_is_one_message_naming_it(qtbot: Any, make_window: Any,
                                                                   simulated: Path, tmp_path: Path) -> None:  # noqa: F811
    good, bad = copy(simulated, tmp_path, "good"), copy(simulated, tmp_path, "bad")
    manifest = bad / "session.json"
    m = json.loads(manifest.read_text())
    m["version"] += 1
    manifest.write_text(json.dumps(m))
    refused_over_a_good_one(qtbot, make_window, good, bad, str(manifest), f"version {m['version']} is not supported")


def test_a_texture_cut_in_its_header_is_one_message_naming_it(qtbot: Any, make_window: Any, simulated: Path,  # noqa: F811
                                                              tmp_path: Path) -> None:
    good, bad = copy(simulated, tmp_path, "good"), copy(simulated, tmp_path, "bad")
    texture = bad / "textures" / "light_02.exr"
    texture.write_bytes(texture.read_bytes()[:300])
    refused_over_a_good_one(qtbot, make_window, good, bad, str(texture), "not a readable image")


def test_a_texture_cut_in_its_pixels_opens_and_is_one_message_where_read(qtbot: Any, make_window: Any,
                                                                         simulated: Path, tmp_path: Path) -> None:  # noqa: F811
    """The headers are whole, so the session opens; the 3-D view and the estimation each say the file once."""
    bad = copy(simulated, tmp_path, "bad")
    texture = bad / "textures" / "light_02.exr"
    data = texture.read_bytes()
    texture.write_bytes(data[:int(len(data) * 0.7)])
    before = snapshot(bad)
    win = make_window(None, None)
    assert open_wait(qtbot, win, bad)
    settle(qtbot, win)
    win.relight.set_texture_light(27)
    win.relight.set_texture_light(2)
    settle(qtbot, win)
    said = messages(win)
    assert len(said) == 1 and str(texture) in said[0] and "could not be read" in said[0], said
    wait_job(qtbot, win, "estimate", win.estimation_panel.row.start.click, TIMEOUT)
    said = messages(win)
    assert len(said) == 2 and str(texture) in said[1], said
    assert snapshot(bad) == before and not (bad / "results").exists()
    assert not [p for p in bad.iterdir() if p.name.startswith(".")]
    one_step(qtbot, win)
    assert len(messages(win)) == 2


@pytest.fixture
def read_only(estimated: Session, tmp_path: Path) -> Iterator[Path]:  # noqa: F811
    """A copy of the estimated duck in a folder no process may write: without write permission, or (for root,
    whom permissions do not stop) bound read-only onto itself."""
    folder = Path(shutil.copytree(estimated.root, tmp_path / "ro"))
    if os.geteuid() != 0:
        modes = {p: p.stat().st_mode for p in [folder, *folder.rglob("*")] if p.is_dir()}
        for p in modes:
            p.chmod(modes[p] & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
        yield folder
        for p, mode in modes.items():
            p.chmod(mode)
        return
    bound = subprocess.run(["mount", "--bind", str(folder), str(folder)], capture_output=True, text=True)
    if bound.returncode != 0:        # a container without CAP_SYS_ADMIN: root ignores modes, no read-only folder
        pytest.skip(f"no read-only folder can be made for root here (mount --bind: {bound.stderr.strip()})")
    try:
        subprocess.run(["mount", "-o", "remount,ro,bind", str(folder)], check=True)
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


def test_a_read_only_folder_is_shown_relit_and_saved_as_and_each_write_is_one_message(
        qtbot: Any, make_window: Any, read_only: Path, tmp_path: Path) -> None:
    with pytest.raises(OSError):
        (read_only / "probe").write_text("x")
    before = snapshot(read_only)
    win = make_window()
    assert open_wait(qtbot, win, read_only)
    settle(qtbot, win)
    assert not messages(win) and win.estimation.maps
    qtbot.waitUntil(win.is_ready, timeout=TIMEOUT)
    win.relight.set_light_relative((120.0, 60.0, 160.0))          # moving the light writes nothing
    qtbot.waitUntil(win.is_ready, timeout=TIMEOUT)
    assert win.relight.mode == "relit" and not messages(win)
    wait_job(qtbot, win, "estimate", win.estimation_panel.row.start.click, TIMEOUT)
    said = messages(win)
    assert len(said) == 1 and str(read_only) in said[0] and "copy the session to a writable place" in said[0], said
    dlg = win.export_dialog()                                       # its default folder: inside the session
    qtbot.addWidget(dlg)
    dlg.export_button.click()
    settle(qtbot, win)
    assert "not writable" in dlg.log.toPlainText() and not dlg.files, dlg.log.toPlainText()
    assert snapshot(read_only) == before
    copy_to = tmp_path / "writable"
    wait_job(qtbot, win, "save_as", lambda: win.rig.save_as(copy_to), TIMEOUT)
    settle(qtbot, win)
    assert win.rig.session.root == copy_to and snapshot(copy_to) == before
    wait_job(qtbot, win, "estimate", win.estimation_panel.row.start.click, TIMEOUT)   # the copy is writable
    assert (copy_to / "results" / "estimation.json").stat().st_mtime_ns > 0 and len(messages(win)) == 1


def test_a_folder_removed_while_browsed_says_so_and_is_not_written_again(qtbot: Any, make_window: Any,
                                                                          estimated: Session, tmp_path: Path) -> None:  # noqa: F811
    """Showing another results folder of a session gone cleared the maps without a word; its export said
    '<session>: No such file or directory'.  Each now says the folder is gone, once, and writes nothing."""
    folder = Path(shutil.copytree(estimated.root, tmp_path / "s"))
    win = make_window()
    assert open_wait(qtbot, win, folder)
    settle(qtbot, win)
    dlg = win.export_dialog()
    qtbot.addWidget(dlg)
    moved = tmp_path / "moved"
    folder.rename(moved)
    before = snapshot(moved)
    shown = win.estimation_panel.shown
    shown.setCurrentText("conventional")
    shown.activated.emit(shown.currentIndex())                     # as a pick in the list does
    settle(qtbot, win)
    said = messages(win)
    assert len(said) == 1 and str(folder) in said[0] and "the session folder is gone" in said[0], said
    assert "conventional" in said[0]
    dlg.export_button.click()
    settle(qtbot, win)
    assert dlg.log.toPlainText().splitlines()[-1] == (f"error: {folder}: the session folder is gone (removed or moved "
                                                      "outside the window): nothing is exported; open the session "
                                                      "where it is now (Session > Open)")
    assert not folder.exists() and snapshot(moved) == before
    assert open_wait(qtbot, win, moved)                             # the window is usable: open it where it is
    settle(qtbot, win)
    assert win.estimation.maps and len(messages(win)) == 1
