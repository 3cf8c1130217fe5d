"""Issue 13: bad input, interruptions, file modes and full disks end in one line, never a traceback."""

from __future__ import annotations

import errno
import os
import signal
import stat
import subprocess
import time
from pathlib import Path

import pytest

from core import atomic
from core.session import Session
from reflectscan.cli import main

ROOT = Path(__file__).resolve().parents[1]
REFLECTSCAN = ROOT / ".venv" / "bin" / "reflectscan"


def one_line_error(code: int, err: str, *names: str, command: str = "") -> str:
    """The single stderr line of an exit-2 refusal; it must name every one of ``names``."""
    assert code == 2, err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip() and ":" in ln and "error" in ln]
    assert len(err.strip().splitlines()) == 1, f"expected one line, got {err!r}"
    line = lines[0]
    assert line.startswith(f"reflectscan {command}".rstrip()), line
    for n in names:
        assert n in line, f"{n!r} not named in {line!r}"
    return line


def run_main(argv: list[str], capfd) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as e:
        code = int(e.code or 0)
    out, err = capfd.readouterr()
    return code, out, err


@pytest.mark.parametrize("argv, option", [
    (["info", "sess\x00ion"], "DIR"),
    (["simulate", "sphere", "--out", "o\x00ut", "--size", "16x8"], "--out"),
    (["render", "s", "--light", "0,0,200", "--out", "a\x00.png"], "--out"),
])
def test_a_nul_character_in_an_argument_is_refused(argv, option, capfd, tmp_path):
    code, out, err = run_main(argv, capfd)
    line = one_line_error(code, err, option, "NUL")
    assert line.startswith(f"reflectscan {argv[0]}: error:")


@pytest.mark.parametrize("delay", [0.15, 0.5, 1.0, 2.0])
def test_ctrl_c_at_any_moment_of_the_start_is_one_line_and_130(make_session, delay):
    s = make_session(lights=(0, 5))
    p = subprocess.Popen([str(REFLECTSCAN), "select", str(s.root)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    if p.returncode == 0:   # finished before the signal: nothing to check but a clean run
        assert "Traceback" not in err
        return
    assert p.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert "interrupted" in err


def test_atomic_writes_honour_the_umask_and_keep_an_existing_mode(tmp_path):
    old = os.umask(0o022)
    try:
        atomic.write_json(tmp_path / "a.json", {"x": 1})
        assert stat.S_IMODE(os.stat(tmp_path / "a.json").st_mode) == 0o644
        os.umask(0o002)
        atomic.write_bytes(tmp_path / "sub" / "b.bin", b"1")
        assert stat.S_IMODE(os.stat(tmp_path / "sub" / "b.bin").st_mode) == 0o664
        assert stat.S_IMODE(os.stat(tmp_path / "sub").st_mode) == 0o775
        d = atomic.make_temp_dir(".tmp-x-", tmp_path)
        assert stat.S_IMODE(os.stat(d).st_mode) == 0o775
        os.chmod(tmp_path / "a.json", 0o640)
        atomic.write_json(tmp_path / "a.json", {"x": 2})
        assert stat.S_IMODE(os.stat(tmp_path / "a.json").st_mode) == 0o640
    finally:
        os.umask(old)


def test_a_session_written_under_umask_022_is_readable_by_others(make_session):
    old = os.umask(0o022)
    try:
        s = make_session(lights=(0,))
    finally:
        os.umask(old)
    for p in [s.root, s.root / "session.json", s.root / "range.exr", s.root / "textures",
              s.root / "textures" / "light_00.exr"]:
        mode = stat.S_IMODE(os.stat(p).st_mode)
        assert mode & 0o044 == 0o044, f"{p} has mode {oct(mode)}"


def test_a_full_disk_names_the_file_not_the_temporary(make_session, monkeypatch):
    s = make_session(lights=(0,))
    before = (s.root / "session.json").read_bytes()

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError) as e:
        s.save_manifest()
    assert e.value.errno == errno.ENOSPC
    assert e.value.filename == str(s.root / "session.json")
    assert (s.root / "session.json").read_bytes() == before
    assert not [p for p in s.root.iterdir() if p.name.startswith(".tmp-")]
    Session.open(s.root)
