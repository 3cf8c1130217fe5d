"""Issue 13: bad input, interruptions, file modes and full disks end in one line, never a traceback."""

from __future__ import annotations

import errno
import os
import re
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


PROGRESS = re.compile(r"^[^:]+: \d+/\d+ \(\d+%\)$")


def one_line_error(code: int, err: str, *names: str, command: str = "") -> str:
    """The single stderr line of an exit-2 refusal (after progress lines); it must name each of ``names``."""
    assert code == 2, err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.strip().splitlines() if not PROGRESS.match(ln.strip("\r"))]
    assert len(lines) == 1, f"expected one line, got {err!r}"
    line = lines[0]
    assert line.startswith(f"reflectscan {command}".rstrip()) and ": error: " in line, line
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


@pytest.mark.parametrize("delay", [0.4, 0.8, 1.5, 2.5])   # after the interpreter's own start-up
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


# ----------------------------------------------------------------- simulate --out
SIM = ["simulate", "sphere", "--size", "16x8", "--lights", "0,1"]


def tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("option, value", [("--noise", "nan"), ("--noise", "-1"), ("--range-noise", "inf"),
                                           ("--seed", "-1"), ("--seed", "1e3"), ("--noise", "Infinity")])
def test_simulate_refuses_bad_numbers_before_writing(tmp_path, capfd, option, value):
    out = tmp_path / "new"
    code, _, err = run_main([*SIM, "--out", str(out), f"{option}={value}"], capfd)
    one_line_error(code, err, option, command="simulate")
    assert not out.exists()


def test_simulate_never_writes_into_or_deletes_a_users_folder(tmp_path, capfd):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    for extra in ([], ["--replace"]):
        code, _, err = run_main([*SIM, "--out", str(out), *extra], capfd)
        one_line_error(code, err, str(out), "notes.txt", command="simulate")
        assert tree(out) == {"notes.txt": b"my notes"}


def test_replace_deletes_only_what_the_simulator_wrote(tmp_path, capfd):
    out = tmp_path / "sim"
    assert run_main([*SIM, "--out", str(out)], capfd)[0] == 0
    (out / "notes.txt").write_text("mine")
    (out / "textures" / "light_07.exr").write_bytes(b"not listed in the manifest")
    (out / "ground_truth" / "photo.jpg").write_bytes(b"mine too")
    code, _, err = run_main([*SIM[:-1], "2", "--out", str(out)], capfd)
    one_line_error(code, err, str(out), "--replace", command="simulate")
    code, _, err = run_main([*SIM[:-1], "2", "--out", str(out), "--replace"], capfd)
    assert code == 0, err
    t = tree(out)
    assert t["notes.txt"] == b"mine" and t["ground_truth/photo.jpg"] == b"mine too"
    assert t["textures/light_07.exr"] == b"not listed in the manifest"
    assert "textures/light_00.exr" not in t and "textures/light_02.exr" in t
    assert Session.open(out).lights == [2]


def test_replace_never_touches_a_captured_session(make_session, capfd):
    s = make_session(lights=(0,), object_info={"name": "duck", "source": "simulator (reflectscan scan --scanner sim)"})
    before = tree(s.root)
    code, _, err = run_main([*SIM, "--out", str(s.root), "--replace"], capfd)
    one_line_error(code, err, "session.json", "not a simulated session", command="simulate")
    assert tree(s.root) == before


def test_a_failed_simulation_removes_what_it_wrote_and_only_that(tmp_path, capfd, monkeypatch):
    from core.errors import InvalidInput
    from core.simulator import Simulator

    def broken(self, light):
        raise InvalidInput("simulated failure in the texture of light 1")
        yield  # a generator, like the real job

    real = Simulator.texture_job
    monkeypatch.setattr(Simulator, "texture_job", lambda self, light: real(self, light) if light == 0
                        else broken(self, light))
    new = tmp_path / "new"
    code, _, err = run_main([*SIM, "--out", str(new)], capfd)
    one_line_error(code, err, "light 1", command="simulate")
    assert not new.exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    (tmp_path / "empty2").mkdir()
    code, _, err = run_main([*SIM, "--out", str(empty)], capfd)
    assert code == 2 and empty.is_dir() and not list(empty.iterdir())
