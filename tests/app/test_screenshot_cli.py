"""``reflectscan gui --session DIR --light X,Y,Z --screenshot FILE.png`` in a subprocess on the test's display."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from core.session import read_uint8 as read_png
from tests.app.test_relight_view import estimated  # noqa: F401  (module fixture: an estimated duck)

ROOT = Path(__file__).resolve().parents[2]


def gui(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    env = dict(os.environ, QT_QPA_PLATFORM="xcb")
    return subprocess.run([sys.executable, "-m", "reflectscan", "gui", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.gui
def test_screenshot_of_an_estimated_session(qtbot: Any, estimated: Any, tmp_path: Path) -> None:  # noqa: F811
    out = tmp_path / "shot.png"
    r = gui("--session", str(estimated.root), "--light", "100,50,200", "--screenshot", str(out))
    assert r.returncode == 0, r.stderr[-2000:]
    img = read_png(out)
    assert img.shape[0] >= 600 and img.shape[1] >= 1000          # the whole window, not one view
    rgb = img[..., :3].astype(int)
    assert rgb.std() > 20                                        # not blank
    # the relit duck: many warm (yellow-orange) pixels, as the albedo is
    warm = (rgb[..., 0] > rgb[..., 2] + 40) & (rgb[..., 1] > rgb[..., 2] + 20)
    assert warm.mean() > 0.02, warm.mean()


@pytest.mark.gui
@pytest.mark.parametrize("case", ["missing", "not_a_session", "bad_light"])
def test_screenshot_of_a_bad_folder_is_exit_2_with_one_line(qtbot: Any, tmp_path: Path, case: str,
                                                            estimated: Any) -> None:  # noqa: F811
    folder = {"missing": tmp_path / "nothing", "not_a_session": tmp_path, "bad_light": estimated.root}[case]
    light = "1,2" if case == "bad_light" else "0,0,200"
    r = gui("--session", str(folder), "--light", light, "--screenshot", str(tmp_path / "x.png"), timeout=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith("reflectscan gui: error:")
    assert ("--light" in lines[0]) if case == "bad_light" else (str(folder) in lines[0])
    assert not (tmp_path / "x.png").exists()


@pytest.mark.gui
@pytest.mark.parametrize("args", [("--light", "abc"), ("--light", "1e9,0,0"),
                                  ("--light", "1e308,0,0", "--screenshot", "SHOT")])
def test_a_bad_light_is_exit_2_with_one_line_with_or_without_a_screenshot(qtbot: Any, tmp_path: Path,
                                                                        estimated: Any, args: tuple) -> None:  # noqa: F811
    """Without --screenshot, --light was parsed after the window opened: 'abc' was a traceback, and 1e9 opened
    a window relit from 1000 km; with it, 1e308 was accepted and rendered with overflows."""
    shot = tmp_path / "x.png"
    r = gui("--session", str(estimated.root), *(str(shot) if a == "SHOT" else a for a in args), timeout=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith("reflectscan gui: error: --light") and not shot.exists()


@pytest.mark.gui
def test_a_screenshot_onto_a_fifo_is_refused_and_never_blocks(qtbot: Any, tmp_path: Path,
                                                              estimated: Any) -> None:  # noqa: F811
    """Qt's save opened the FIFO and waited for a reader (a frozen command); its save also wrote in place."""
    shot = tmp_path / "x.png"
    os.mkfifo(shot)
    r = gui("--session", str(estimated.root), "--screenshot", str(shot), timeout=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "not a regular file" in lines[0] and str(shot) in lines[0], r.stderr
    assert shot.is_fifo()


def test_the_windows_screenshot_is_written_whole_or_not_at_all(make_window: Any, tmp_path: Path) -> None:
    win = make_window()
    shot = tmp_path / "w.png"
    assert win.save_screenshot(shot)
    assert read_png(shot).shape[0] > 100 and not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp-")]
    fifo = tmp_path / "f.png"
    os.mkfifo(fifo)
    assert not win.save_screenshot(fifo) and fifo.is_fifo()      # refused at once: Qt would have waited


def test_python_m_app_refuses_an_option_given_twice(capsys: pytest.CaptureFixture[str]) -> None:
    """``python -m app --size 64x32 --size 128x64`` opened the window at 128 x 64 without a word, as the CLI's
    commands did before round 12; it now refuses the second one as they do."""
    from app.launch import parse_args
    with pytest.raises(SystemExit) as e:
        parse_args(["--size", "64x32", "--size", "128x64"])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1 and "--size" in err[0] and "more than once" in err[0], err
    assert parse_args(["--size", "64x32"]).size == "64x32"


@pytest.mark.parametrize("args, names", [(["--scanner", "serial:/dev/reflectscan-none"], "/dev/reflectscan-none"),
                                         (["--mover", "serial:/dev/reflectscan-gone"], "/dev/reflectscan-gone"),
                                         (["--scanner", "laser"], "--scanner"), (["--mover", "sim:duck"], "--mover"),
                                         (["--size", "abc"], "--size")])
def test_python_m_app_refuses_a_bad_device_or_size_in_one_line(capsys: pytest.CaptureFixture[str], args: list[str],
                                                               names: str) -> None:
    """``python -m app --scanner serial:PORT`` with a port that does not open (or a bad spec or size) raised a
    traceback out of main(); ``reflectscan gui`` said it in one line. Now both do, exit 2, before any window.
    A mover's port that does not open was reported inside the window (the scanner's was one line): now the same."""
    from app.launch import main
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("reflectscan gui: error: ") and names in err[0], err


def test_the_device_pickers_follow_the_devices_the_window_opened_on(make_window: Any) -> None:
    """Reconnect reopens the pickers' devices; they said sim:duck whatever --scanner gave, so a serial scanner
    lost was replaced by a simulated one (main() now sets them, DevicePanel.show_specs)."""
    from hardware.device_spec import parse_spec
    win = make_window(None, None)
    win.devices.show_specs(parse_spec("serial:/dev/ttyACM7", "--scanner"), parse_spec("serial:/dev/ttyUSB3", "--mover"))
    assert (win.devices.scanner_spec(), win.devices.mover_spec()) == ("serial:/dev/ttyACM7", "serial:/dev/ttyUSB3")
    win.devices.show_specs(parse_spec("sim:vase", "--scanner"), parse_spec("sim", "--mover", sim_arg=False))
    assert (win.devices.scanner_spec(), win.devices.mover_spec()) == ("sim:vase", "sim")
    win.devices.show_specs(parse_spec("sim:teapot.obj", "--scanner"), parse_spec("sim", "--mover", sim_arg=False))
    assert win.devices.scanner_spec() == "sim:teapot.obj"
