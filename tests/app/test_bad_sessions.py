"""Opening broken or unusual session folders in the window: one message naming the file, no exception in a slot,
and the window keeps working (found by fuzzing the window's inputs)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from core.session import Session
from core.sim import simulate_session
from tests.app.test_workflow import open_wait

TIMEOUT = 60000


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: Any) -> Path:
    """A 64 x 32 duck with two textures (built once; tests copy it)."""
    folder = tmp_path_factory.mktemp("bad") / "duck"
    simulate_session(folder, "duck", size=(64, 32), lights=[2, 27], interreflection=False)
    return folder


def copy(simulated: Path, tmp_path: Path, name: str) -> Path:
    shutil.copytree(simulated, tmp_path / name)
    return tmp_path / name


def messages(win: Any) -> list[str]:
    """What the window said, but for the "Cancelled" of the selection stopped by :func:`one_step`."""
    return [p.message for p in win.notifier.history if not p.cancelled]


def one_step(qtbot: Any, win: Any) -> None:
    """The window still works: one selection step on the open session (the range predicted in a worker)."""
    with qtbot.waitSignal(win.selection.step, timeout=TIMEOUT):
        win.selection_panel.step_button.click()
    with qtbot.waitSignal(win.jobs.running, timeout=TIMEOUT, check_params_cb=lambda k, on: k == "selection"):
        win.selection_panel.stop_button.click()
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)


def test_a_truncated_range_is_one_message_and_the_window_keeps_its_session(qtbot: Any, make_window: Any,
                                                                         simulated: Path, tmp_path: Path) -> None:
    """Session.open reads headers only: the pixels of a truncated range.exr were first read by a slot of
    session_changed, which raised out of it (a traceback in the event loop), and the window showed a
    session it could not use."""
    good = copy(simulated, tmp_path, "good")
    bad = copy(simulated, tmp_path, "bad")
    rng = bad / "range.exr"
    rng.write_bytes(rng.read_bytes()[:500])
    win = make_window(None, None)
    assert open_wait(qtbot, win, good)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    assert not open_wait(qtbot, win, bad)
    assert messages(win) == [messages(win)[0]] and str(rng) in messages(win)[0]
    assert win.rig.session.root == good and win.windowTitle() == "ReflectScan - good"
    assert win.selection.session.root == good and win.estimation.session.root == good
    one_step(qtbot, win)
    assert len(messages(win)) == 1


@pytest.mark.parametrize("text", ["{", '{"lights": [2], "excluded": ["x"]}', '{"lights": [2], "excluded": 5}',
                                  '{"lights": [2], "excluded": [99]}'])
def test_a_bad_selection_file_is_one_message_and_the_session_opens(qtbot: Any, make_window: Any, simulated: Path,
                                                                   tmp_path: Path, text: str) -> None:
    """selection.json is read by a slot of session_changed: a corrupt one raised out of it (InvalidSession,
    ValueError, TypeError) with no message; its 'excluded' list was not checked at all.  (The ground truth's
    inspection reads it too, for the normal window, and says so naming it.)"""
    folder = copy(simulated, tmp_path, "s")
    sel = folder / "selection.json"
    sel.write_text(text)
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    assert messages(win) and "the selection starts without it" in messages(win)[0]
    assert win.selection.session.root == folder and win.selection.excluded == set()
    one_step(qtbot, win)
    assert 1 <= len(messages(win)) <= 2 and all(m.startswith(f"{sel}: ") for m in messages(win)), messages(win)
    assert sel.read_text() == text                 # not written over by a step: only a run's end writes it


def test_a_range_under_another_name_opens(qtbot: Any, make_window: Any, simulated: Path, tmp_path: Path) -> None:
    """The manifest names the range image; the selection looked for 'range.exr' (FileNotFoundError in a slot)."""
    folder = copy(simulated, tmp_path, "s")
    manifest = json.loads((folder / "session.json").read_text())
    manifest["range"] = "scan.exr"
    (folder / "range.exr").rename(folder / "scan.exr")
    (folder / "session.json").write_text(json.dumps(manifest))
    assert Session.open(folder).valid.any()
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    assert win.selection.session.root == folder
    one_step(qtbot, win)
    assert not messages(win), messages(win)


def test_a_texture_whose_pixels_break_the_contract_is_one_message_and_the_window_keeps_working(
        qtbot: Any, make_window: Any, simulated: Path, tmp_path: Path) -> None:
    """Session.open reads the textures' headers only; a texture with NaN in only some channels of a pixel (or
    one whose NaN a lossy DWAA compression turned into numbers) is found when its pixels are first read.  The
    3-D view's texture colours read it in a job's result slot: InvalidSession raised out of the slot (a
    traceback in the event loop).  Now it is one message naming the file; the session stays open, the view
    draws no colours for that texture and the window keeps working."""
    import OpenImageIO as oiio
    folder = copy(simulated, tmp_path, "s")
    tex = folder / "textures" / "light_02.exr"
    inp = oiio.ImageInput.open(str(tex))
    names, data = list(inp.spec().channelnames), inp.read_image(oiio.FLOAT)
    inp.close()
    h, w = next(iter(zip(*((data[..., 0] == data[..., 0]).nonzero()), strict=True)))
    data[h, w, names.index("G")] = float("nan")
    out = oiio.ImageOutput.create(str(tex))
    spec = oiio.ImageSpec(data.shape[1], data.shape[0], 3, oiio.FLOAT)
    spec.channelnames = tuple(names)
    assert out.open(str(tex), spec) and out.write_image(data)
    out.close()
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    qtbot.waitUntil(lambda: bool(messages(win)), timeout=TIMEOUT)
    assert len(messages(win)) == 1 and f"{tex}: some pixels have NaN in only some of R, G, B" in messages(win)[0]
    assert win.rig.session.root == folder
    one_step(qtbot, win)
    assert len(messages(win)) == 1


def test_a_one_row_session_opens_with_one_message(qtbot: Any, make_window: Any, simulated: Path,
                                                 tmp_path: Path) -> None:
    """A 64 x 1 session is valid (width and height are positive integers) but has no mesh: the 3-D view and
    the pixel inspector both said "no four neighbouring valid range pixels", so the same line came twice."""
    import OpenImageIO as oiio
    folder = copy(simulated, tmp_path, "s")
    manifest = json.loads((folder / "session.json").read_text())
    row, pitch = 16, 300.0 / manifest["height"]
    for f in [manifest["range"], *(e["file"] for e in manifest["textures"]),
              *(f"ground_truth/{p.name}" for p in (folder / "ground_truth").glob("*.exr"))]:
        inp = oiio.ImageInput.open(str(folder / f))
        names, data = list(inp.spec().channelnames), inp.read_image(oiio.FLOAT)
        inp.close()
        data = data.reshape(data.shape[0], data.shape[1], -1)[row:row + 1].copy()
        spec = oiio.ImageSpec(data.shape[1], 1, data.shape[2], oiio.FLOAT)
        spec.channelnames = tuple(names)
        out = oiio.ImageOutput.create(str(folder / f))
        assert out.open(str(folder / f), spec) and out.write_image(data)
        out.close()
    manifest["height"] = 1
    manifest["rig"]["range_rows_mm"] = {"top": 150.0 - row * pitch, "bottom": 150.0 - (row + 1) * pitch}
    (folder / "session.json").write_text(json.dumps(manifest))
    assert Session.open(folder).valid.sum() > 10
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    qtbot.waitUntil(lambda: bool(messages(win)), timeout=TIMEOUT)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    qtbot.wait(200)
    assert len(messages(win)) == 1 and "no four neighbouring valid range pixels" in messages(win)[0], messages(win)
    assert win.rig.session.root == folder


@pytest.mark.parametrize("text", ['{"normal_window": 4}', '{"thresholds": {"th1_deg": "x"}}', "[" * 100000])
def test_a_bad_estimation_summary_is_one_message_naming_it(qtbot: Any, make_window: Any, simulated: Path,
                                                           tmp_path: Path, text: str) -> None:
    """fuzz4: the pixel inspector read results/estimation.json with plain json.loads: a normal window of 4 or a
    threshold "x" raised ValueError (a message naming no file), deep nesting a RecursionError; the relight
    panel's reader of the same file let the RecursionError out of a slot of session_changed."""
    from core.estimation import estimate_job
    from core.progress import run
    folder = copy(simulated, tmp_path, "s")
    run(estimate_job(Session.open(folder), "radiosity"))
    summary = folder / "results" / "estimation.json"
    summary.write_text(text)
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    qtbot.waitUntil(lambda: bool(messages(win)), timeout=TIMEOUT)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    qtbot.wait(200)
    assert len(messages(win)) == 1 and messages(win)[0].startswith(f"{summary}: "), messages(win)
    assert win.rig.session.root == folder
