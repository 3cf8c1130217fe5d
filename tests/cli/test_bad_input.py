"""Issue 13: bad input, interruptions, file modes and full disks end in one line, never a traceback."""

from __future__ import annotations

import errno
import os
import re
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from core.session import Session, atomic
from reflectscan.cli import main

ROOT = Path(__file__).resolve().parents[2]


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


@pytest.mark.parametrize("argv, option", [
    (["info", "sess\x00ion"], "DIR"),
    (["simulate", "sphere", "--out", "o\x00ut", "--size", "16x8"], "--out"),
    (["render", "s", "--light", "0,0,200", "--out", "a\x00.png"], "--out"),
])
def test_a_nul_character_in_an_argument_is_refused(argv, option, cli, tmp_path):
    code, out, err = cli(argv)
    line = one_line_error(code, err, option, "NUL")
    assert line.startswith(f"reflectscan {argv[0]}: error:")


@pytest.mark.parametrize("delay", [0.4, 0.8, 1.5, 2.5])   # after the interpreter's own start-up
def test_ctrl_c_at_any_moment_of_the_start_is_one_line_and_130(make_session, delay, reflectscan_command):
    s = make_session(lights=(0, 5))
    p = subprocess.Popen([*reflectscan_command, "select", str(s.root)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    if p.returncode in (0, -signal.SIGINT):
        # finished before the signal, or it came while the interpreter shut down (Python restores the
        # default disposition then: the shell reports 130): nothing to check but a clean run
        assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
        return
    assert p.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    # a slow start may have printed progress lines before the signal came: one line besides them
    lines = [ln for ln in err.strip().splitlines() if not PROGRESS.match(ln.strip("\r"))]
    assert len(lines) == 1 and "interrupted" in lines[0], err


@pytest.mark.parametrize("stop, code, word", [(KeyboardInterrupt(), 130, "interrupted"),
                                              (None, 143, "terminated by SIGTERM")])
def test_ctrl_c_turned_into_an_import_error_by_native_code_is_one_line(make_session, cli, monkeypatch, stop,
                                                                        code, word):
    """A Ctrl-C during a C extension's import (scipy.stats' pybind11 modules, imported lazily by
    ``select``) reaches Python as ``ImportError: initialization failed`` raised from it: seen under
    load, a traceback and exit 1.  Any error with an interrupt behind it ends as the interrupt does."""
    from core.scene import normal_window
    from reflectscan import cli as cli_module

    stop = stop if stop is not None else cli_module.Terminated(signal.SIGTERM)

    def interrupted_import(*a, **k):
        try:
            raise stop
        except KeyboardInterrupt as e:
            raise ImportError("initialization failed") from e

    monkeypatch.setattr(normal_window, "range_noise_mm", interrupted_import)
    s = make_session(lights=(0, 5))
    ran = cli(["select", str(s.root), "--normal-window", "auto"])
    assert ran.code == code, ran.err
    lines = [ln for ln in ran.err.strip().splitlines() if not PROGRESS.match(ln.strip("\r"))]
    assert len(lines) == 1 and word in lines[0] and "Traceback" not in ran.err, ran.err


def test_a_ctrl_c_python_cannot_raise_is_delivered_again(make_session, cli, monkeypatch):
    """A Ctrl-C landing in a weakref callback of the import machinery was printed as "Exception ignored
    in ..." with its traceback and lost: the run went on to exit 0 (seen under two test workers)."""
    import gc

    from core.scene import normal_window

    class Interrupted:
        def __del__(self):
            raise KeyboardInterrupt

    def lost_interrupt(*a, **k):
        Interrupted()          # dropped at once: its __del__ raises where Python cannot propagate it
        gc.collect()
        return 0.0

    monkeypatch.setattr(normal_window, "range_noise_mm", lost_interrupt)
    s = make_session(lights=(0, 5))
    ran = cli(["select", str(s.root), "--normal-window", "auto"])
    assert ran.code == 130, ran.err
    assert "Exception ignored" not in ran.err and "Traceback" not in ran.err, ran.err
    lines = [ln for ln in ran.err.strip().splitlines() if not PROGRESS.match(ln.strip("\r"))]
    assert len(lines) == 1 and "interrupted" in lines[0], ran.err


def test_an_error_without_an_interrupt_behind_it_is_not_taken_for_one(make_session, cli, monkeypatch):
    from core.scene import normal_window

    def broken(*a, **k):
        raise ImportError("initialization failed")

    monkeypatch.setattr(normal_window, "range_noise_mm", broken)
    s = make_session(lights=(0, 5))
    with pytest.raises(ImportError):
        cli(["select", str(s.root), "--normal-window", "auto"])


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
def test_simulate_refuses_bad_numbers_before_writing(tmp_path, cli, option, value):
    out = tmp_path / "new"
    code, _, err = cli([*SIM, "--out", str(out), f"{option}={value}"])
    one_line_error(code, err, option, command="simulate")
    assert not out.exists()


def test_simulate_never_writes_into_or_deletes_a_users_folder(tmp_path, cli):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    for extra in ([], ["--replace"]):
        code, _, err = cli([*SIM, "--out", str(out), *extra])
        one_line_error(code, err, str(out), "notes.txt", command="simulate")
        assert tree(out) == {"notes.txt": b"my notes"}


def test_replace_deletes_only_what_the_simulator_wrote(tmp_path, cli):
    out = tmp_path / "sim"
    assert cli([*SIM, "--out", str(out)])[0] == 0
    (out / "notes.txt").write_text("mine")
    (out / "textures" / "light_07.exr").write_bytes(b"not listed in the manifest")
    (out / "ground_truth" / "photo.jpg").write_bytes(b"mine too")
    code, _, err = cli([*SIM[:-1], "2", "--out", str(out)])
    one_line_error(code, err, str(out), "--replace", command="simulate")
    code, _, err = cli([*SIM[:-1], "2", "--out", str(out), "--replace"])
    assert code == 0, err
    t = tree(out)
    assert t["notes.txt"] == b"mine" and t["ground_truth/photo.jpg"] == b"mine too"
    assert t["textures/light_07.exr"] == b"not listed in the manifest"
    assert "textures/light_00.exr" not in t and "textures/light_02.exr" in t
    assert Session.open(out).lights == [2]


def test_replace_never_touches_a_captured_session(make_session, cli):
    s = make_session(lights=(0,), object_info={"name": "duck", "source": "simulator (reflectscan scan --scanner sim)"})
    before = tree(s.root)
    code, _, err = cli([*SIM, "--out", str(s.root), "--replace"])
    one_line_error(code, err, "session.json", "not a simulated session", command="simulate")
    assert tree(s.root) == before


def test_a_failed_simulation_removes_what_it_wrote_and_only_that(tmp_path, cli, monkeypatch):
    from core.errors import InvalidInput
    from core.sim.simulator import Simulator

    def broken(self, light):
        raise InvalidInput("simulated failure in the texture of light 1")
        yield  # a generator, like the real job

    real = Simulator.texture_job
    monkeypatch.setattr(Simulator, "texture_job", lambda self, light: real(self, light) if light == 0
                        else broken(self, light))
    new = tmp_path / "new"
    code, _, err = cli([*SIM, "--out", str(new)])
    one_line_error(code, err, "light 1", command="simulate")
    assert not new.exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    (tmp_path / "empty2").mkdir()
    code, _, err = cli([*SIM, "--out", str(empty)])
    assert code == 2 and empty.is_dir() and not list(empty.iterdir())


# ----------------------------------------------------------------- locks and stale leftovers
def test_a_second_writer_is_refused_naming_the_first(make_session, cli):
    from core.session.lock import SessionLock
    s = make_session(lights=(0, 5))
    with SessionLock(s.root, "reflectscan scan"):
        for argv in (["estimate", str(s.root)], ["select", str(s.root)],
                     ["scan", "--scanner", "sim:sphere", "--size", "32x16", "--out", str(s.root), "--resume"]):
            code, _, err = cli(argv)
            one_line_error(code, err, str(s.root), f"pid {os.getpid()}", "reflectscan scan", command=argv[0])
        assert not (s.root / "results").exists() and not (s.root / "selection.json").exists()
    assert not (s.root / ".reflectscan.lock").exists()


def test_a_lock_left_by_a_killed_writer_does_not_block(make_session, cli):
    s = make_session(lights=(0, 5))
    code = ("import sys, os; from core.session.lock import SessionLock; "
            "SessionLock(sys.argv[1], 'reflectscan scan').acquire(); print('held', flush=True); "
            "import time; time.sleep(60)")
    p = subprocess.Popen([sys.executable, "-c", code, str(s.root)],
                         stdout=subprocess.PIPE, text=True, cwd=ROOT)
    assert p.stdout.readline().strip() == "held"
    code2, _, err = cli(["select", str(s.root)])
    one_line_error(code2, err, f"pid {p.pid}", command="select")
    p.kill()
    p.wait()
    p.stdout.close()
    assert (s.root / ".reflectscan.lock").exists()      # SIGKILL: the file stays, the lock does not
    code2, _, err = cli(["select", str(s.root)])
    assert code2 == 0, err


def test_stale_leftovers_of_crashed_writers_are_cleaned(make_session, cli):
    s = make_session(lights=(0, 5))
    (s.root / ".tmp-results-abc").mkdir()
    (s.root / ".tmp-session.json.x.json").write_text("{")
    old = s.root / ".old-results-4242"
    old.mkdir()
    (old / "albedo.exr").write_bytes(b"an earlier result")
    code, _, err = cli(["estimate", str(s.root), "--method", "conventional"])
    assert code == 0, err
    names = sorted(p.name for p in s.root.iterdir())
    assert not [n for n in names if n.startswith((".tmp-", ".old-"))], names
    assert (s.root / "results" / "albedo.exr").read_bytes() != b"an earlier result"


def test_an_old_results_folder_goes_back_when_the_crash_lost_the_results(make_session):
    from core.session.lock import clean_stale
    s = make_session(lights=(0, 5))
    old = s.root / ".old-results-4242"
    old.mkdir()
    (old / "albedo.exr").write_bytes(b"earlier")
    clean_stale(s.root)
    assert (s.root / "results" / "albedo.exr").read_bytes() == b"earlier"


# ----------------------------------------------------------------- scan
SCAN = ["scan", "--scanner", "sim:sphere", "--size", "16x8"]


def test_scan_refuses_bad_lights_before_writing_anything(tmp_path, cli):
    out = tmp_path / "s"
    for lights in ("1,99", "1,x", "-3"):
        code, _, err = cli([*SCAN, "--out", str(out), f"--lights={lights}"])
        assert code == 2 and "Traceback" not in err, err
        assert not out.exists(), lights


def test_resume_refuses_another_object_size_or_rig(tmp_path, cli):
    import json
    out = tmp_path / "s"
    assert cli([*SCAN, "--out", str(out), "--lights", "1"])[0] == 0
    before = tree(out)
    code, _, err = cli(["scan", "--scanner", "sim:duck", "--size", "16x8", "--out", str(out),
                             "--lights", "2", "--resume"])
    one_line_error(code, err, "session.json", "'sphere'", "'duck'", command="scan")
    code, _, err = cli([*SCAN[:-1], "32x8", "--out", str(out), "--lights", "2", "--resume"])
    one_line_error(code, err, "16 x 8", command="scan")
    m = json.loads((out / "session.json").read_text())
    m["rig"]["camera_head_mm"][2] += 50.0
    (out / "session.json").write_text(json.dumps(m))
    code, _, err = cli([*SCAN, "--out", str(out), "--lights", "2", "--resume"])
    one_line_error(code, err, "session.json", "another rig", command="scan")
    assert {k: v for k, v in tree(out).items() if k != "session.json"} == \
        {k: v for k, v in before.items() if k != "session.json"}


def test_resume_uses_the_recorded_rig(tmp_path, cli):
    import json

    import numpy as np
    ref, out = tmp_path / "ref", tmp_path / "s"
    assert cli([*SCAN, "--out", str(ref), "--lights", "2"])[0] == 0
    assert cli([*SCAN, "--out", str(out), "--lights", "1"])[0] == 0
    m = json.loads((out / "session.json").read_text())
    m["rig"]["light_intensity"] *= 2.0
    m["rig"]["mover_xy_mm"][2] = [1.0, 2.0]
    (out / "session.json").write_text(json.dumps(m))
    code, _, err = cli([*SCAN, "--out", str(out), "--lights", "1,2", "--resume"])
    assert code == 0, err
    a, b = Session.open(ref).texture(2), Session.open(out).texture(2)
    ok = np.isfinite(a) & (a > 1e-4)
    assert ok.sum() > 10
    assert np.allclose(b[ok] / a[ok], 2.0, rtol=1e-3)
    assert main(["info", str(out)]) == 0


def test_resume_refuses_another_scanner(tmp_path, cli):
    import json
    out = tmp_path / "s"
    assert cli([*SCAN, "--out", str(out), "--lights", "1"])[0] == 0
    m = json.loads((out / "session.json").read_text())
    m["scanner"]["serial"] = "OTHER-123"
    (out / "session.json").write_text(json.dumps(m))
    code, _, err = cli([*SCAN, "--out", str(out), "--lights", "2", "--resume"])
    one_line_error(code, err, "OTHER-123", command="scan")


# ----------------------------------------------------------------- results commands
@pytest.fixture(scope="module")
def estimated(tmp_path_factory):
    """A small simulated sphere with radiosity and conventional results (built once)."""
    out = tmp_path_factory.mktemp("est") / "sphere"
    assert main(["simulate", "sphere", "--out", str(out), "--size", "32x16", "--lights", "0,5,20,33,40"]) == 0
    assert main(["estimate", str(out)]) == 0
    assert main(["estimate", str(out), "--method", "conventional", "--results", "conventional"]) == 0
    return out


@pytest.mark.parametrize("extra, named", [
    (["--exposure", "0"], "--exposure"), (["--exposure", "nan"], "--exposure"), (["--exposure=-1"], "--exposure"),
    (["--light", "0,0,0"], "inside the object"), (["--light", "0,0,30"], "inside the object"),
    (["--light", "0,30,10"], "inside the object"),
    (["--light", "1e308,0,200"], "from the object")])              # fuzz2: rendered, the light at inf
def test_render_refuses_a_useless_exposure_or_a_light_inside(estimated, tmp_path, cli, extra, named):
    light = [] if extra[0] == "--light" else ["--light", "0,0,200"]      # an option is given once (fuzz12)
    argv = ["render", str(estimated), *light, "--size", "16x16", "--out", str(tmp_path / "r.png")]
    code, _, err = cli(argv + extra)
    one_line_error(code, err, named, command="render")
    assert not (tmp_path / "r.png").exists()


def test_render_outside_still_works(estimated, tmp_path, cli):
    for light in ("0,0,200", "0,0,70", "0,300,0", "150,0,0"):
        code, _, err = cli(["render", str(estimated), "--light", light, "--size", "16x16",
                            "--out", str(tmp_path / "r.png"), "--replace"])
        assert code == 0, (light, err)


@pytest.mark.parametrize("stem", ["../../x", "/tmp/abs", "..", "range", "textures/x", "results/albedo",
                                  "ground_truth/albedo", ".hidden", "textures/../../x", "  "])
def test_compare_writes_only_inside_the_session_and_never_over_its_files(estimated, cli, stem):
    before = tree(estimated)
    outside = sorted(p.name for p in estimated.parent.parent.iterdir())
    code, _, err = cli(["compare", str(estimated), "results", "conventional", "--out", stem])
    one_line_error(code, err, "--out", command="compare")
    assert tree(estimated) == before
    assert sorted(p.name for p in estimated.parent.parent.iterdir()) == outside


def test_compare_scale_and_folder_names(estimated, cli):
    for argv, named in ((["--scale=-1"], "--scale"), (["--scale", "0"], "--scale"), (["--scale", "inf"], "--scale")):
        code, _, err = cli(["compare", str(estimated), "results", "conventional", *argv])
        one_line_error(code, err, named, command="compare")
    code, _, err = cli(["compare", str(estimated), "results", "../sphere/conventional"])
    one_line_error(code, err, "../sphere/conventional", command="compare")
    code, _, err = cli(["compare", str(estimated), "results", "conventional", "--out", "sub/../cmp"])
    assert code == 0, err
    assert (estimated / "cmp.exr").is_file() and (estimated / "cmp.png").is_file()


@pytest.mark.parametrize("damage", ["empty", "half", "garbage", "fifo"])
def test_a_damaged_cache_is_rebuilt_with_a_note(estimated, cli, damage, caplog):
    cache = estimated / "cache" / "formfactors.npz"
    good = cache.read_bytes()
    cache.unlink()
    if damage == "fifo":
        os.mkfifo(cache)
    else:
        cache.write_bytes({"empty": b"", "half": good[: len(good) // 2], "garbage": b"PK\x03\x04" + b"x" * 50}[damage])
    code, out, err = cli(["estimate", str(estimated), "--results", "again"])
    assert code == 0, err
    assert cache.is_file() and cache.read_bytes() == good
    if damage != "fifo":
        assert "damaged cache file, rebuilt" in caplog.text
    code, out, err = cli(["residuals", str(estimated), "--results", "again"])
    assert code == 0, err


def test_a_cache_whose_zip_asks_a_newer_version_is_rebuilt_by_every_reader(estimated, cli):
    """A flipped bit in the zip's central directory (the version needed to extract: 13.6) made
    ``zipfile`` raise NotImplementedError, a traceback in ``residuals`` (found by test_fuzz.py)."""
    cache = estimated / "cache" / "formfactors.npz"
    good = cache.read_bytes()
    at = good.index(b"PK\x01\x02") + 6                     # the central directory entry's version needed
    cache.write_bytes(good[:at] + (136).to_bytes(2, "little") + good[at + 2:])
    code, _, err = cli(["residuals", str(estimated)])
    assert code == 0, err
    assert cache.read_bytes() == good                      # rebuilt


def test_estimate_with_nothing_to_estimate_keeps_the_earlier_results(make_session, cli):
    import numpy as np
    s = make_session(lights=(0, 5))
    assert cli(["estimate", str(s.root), "--method", "conventional"]).code == 0
    before = tree(s.root / "results")
    saturated = {light: np.where(np.isnan(s.texture(light)), np.nan, 3.0 * s.rig.full_scale).astype(np.float32)
                 for light in (0, 5)}      # every observation saturated: no pixel is usable
    for light, img in saturated.items():
        s.add_texture(light, img)
    code, _, err = cli(["estimate", str(s.root), "--method", "conventional"])
    one_line_error(code, err, str(s.root), "no pixel got an albedo", command="estimate")
    assert tree(s.root / "results") == before


@pytest.mark.parametrize("target", ["range.exr", "results/albedo.exr", "ground_truth/albedo.exr",
                                    "textures/light_00.exr", "textures/new.png",
                                    # fuzz2: these were written over (only the three maps were guarded)
                                    "results/specular_status.png", "results/completed_geometry.png",
                                    "results/preview/albedo.png", "ground_truth/normals.exr",
                                    "conventional/specular_status.png"])
def test_render_never_writes_over_the_sessions_images(estimated, cli, target):
    before = tree(estimated)
    code, _, err = cli(["render", str(estimated), "--light", "0,0,200", "--size", "16x16",
                             "--out", str(estimated / target)])
    one_line_error(code, err, "--out", "own images", command="render")
    assert tree(estimated) == before


def test_estimate_never_replaces_a_folder_of_the_user(make_session, cli):
    s = make_session(lights=(0, 5))
    (s.root / "photos").mkdir()
    (s.root / "photos" / "cup.jpg").write_bytes(b"my photo")
    code, _, err = cli(["estimate", str(s.root), "--method", "conventional", "--results", "photos"])
    one_line_error(code, err, "--results", "photos", command="estimate")
    assert (s.root / "photos" / "cup.jpg").read_bytes() == b"my photo"
    assert cli(["estimate", str(s.root), "--method", "conventional"])[0] == 0
    assert cli(["estimate", str(s.root), "--method", "conventional"])[0] == 0   # replaces its own


# ----------------------------------------------------------------- fuzz2
@pytest.fixture
def estimated_copy(estimated, tmp_path):
    """A copy of the estimated sphere that a test may damage."""
    import shutil
    out = tmp_path / "sphere"
    shutil.copytree(estimated, out)
    return out


def test_an_output_path_that_is_a_link_loop_is_one_line(estimated_copy, tmp_path, cli):
    """Path.resolve() raised RuntimeError('Symlink loop') out of render and compare (a traceback)."""
    loop = tmp_path / "loop.png"
    loop.symlink_to(loop)
    code, _, err = cli(["render", str(estimated_copy), "--light", "0,0,200", "--size", "16x16", "--out", str(loop)])
    one_line_error(code, err, "--out", str(loop), "loops", command="render")
    (estimated_copy / "loopcmp.exr").symlink_to("loopcmp.exr")
    code, _, err = cli(["compare", str(estimated_copy), "results", "conventional", "--out", "loopcmp"])
    one_line_error(code, err, "--out", "loopcmp.exr", "loops", command="compare")


@pytest.mark.parametrize("value", [4, 1, 17, -3, 100001])
def test_a_bad_normal_window_in_selection_json_names_the_file(make_session, cli, value):
    """selection.json's normal_window out of 3..15 was reported as the option --normal-window, never given (a
    wider window, 17, is a window: the line suggests the option to fit with another, fuzz13)."""
    s = make_session(lights=(0, 5))
    (s.root / "selection.json").write_text(f'{{"lights": [0, 5], "normal_window": {value}}}')
    code, _, err = cli(["estimate", str(s.root), "--method", "conventional"])
    line = one_line_error(code, err, str(s.root / "selection.json"), "normal_window", str(value), command="estimate")
    assert ("--normal-window" in line) == (value == 17) and not line.startswith("reflectscan estimate: error: --")
    assert not (s.root / "results").exists()


@pytest.mark.parametrize("name, make, problem", [
    ("albedo.exr", lambda a: np.where(np.isnan(a), a, np.inf), "infinite"),
    ("albedo.exr", lambda a: -a - 1.0, "reflectance is not negative"),
    ("albedo.exr", lambda a: a * np.nan, "no estimated pixel"),
    ("specular.exr", lambda a: np.nan_to_num(a) - 1.0, "reflectance is not negative"),
    ("roughness.exr", lambda a: np.nan_to_num(a) - 1.0, "sigma is not negative"),
])
@pytest.mark.parametrize("command", ["render", "residuals", "export"])
def test_maps_with_impossible_values_are_refused_naming_the_file(estimated_copy, tmp_path, cli, name, make,
                                                                 problem, command):
    """Negative reflectance, sigma < 0 were rendered and exported; inf and all-NaN gave a message naming no file."""
    from core.session import images
    p = estimated_copy / "results" / name
    channels = ("Y",) if name == "roughness.exr" else ("R", "G", "B")
    images.write_exr(p, make(images.read_channels(p, channels)), channels)
    argv = {"render": ["--light", "0,0,200", "--size", "16x16", "--out", str(tmp_path / "r.png")],
            "residuals": ["--angle-samples", "2"],
            "export": ["--format", "ply", "--out", str(tmp_path / "m.ply")]}[command]
    code, _, err = cli([command, str(estimated_copy), *argv])
    one_line_error(code, err, str(p), problem, command=command)
    assert not (tmp_path / "r.png").exists() and not (tmp_path / "m.ply").exists()


def test_export_never_replaces_existing_files_without_replace(estimated, tmp_path, cli):
    """An OBJ export wrote over the user's files beside it (x.mtl, x_albedo.png, ...) without a word."""
    out = tmp_path / "x.obj"
    mine = tmp_path / "x_albedo.png"
    mine.write_bytes(b"my texture")
    code, _, err = cli(["export", str(estimated), "--format", "obj", "--out", str(out)])
    one_line_error(code, err, "--out", str(mine), "--replace", command="export")
    assert mine.read_bytes() == b"my texture" and not out.exists()
    mine.unlink()
    assert cli(["export", str(estimated), "--format", "obj", "--out", str(out)]).code == 0
    before = tree(tmp_path)
    code, _, err = cli(["export", str(estimated), "--format", "obj", "--out", str(out)])
    one_line_error(code, err, "--out", str(out), "already exists", command="export")
    assert tree(tmp_path) == before
    code, out_text, err = cli(["export", str(estimated), "--format", "obj", "--out", str(out), "--replace"])
    assert code == 0, err
    written = {Path(f.strip()) for f in out_text.split(":", 1)[1].split(",")}
    from core.export import export_files
    assert written == set(export_files(out, "obj"))          # the list the refusal checks is what is written
    for fmt in ("ply", "glb"):
        target = tmp_path / f"m.{fmt}"
        target.write_bytes(b"mine")
        code, _, err = cli(["export", str(estimated), "--format", fmt, "--out", str(target)])
        one_line_error(code, err, str(target), "already exists", command="export")
        assert target.read_bytes() == b"mine"


@pytest.mark.parametrize("intensity, median", [(1e-3, "e+"), (1e15, "e-")])   # 1e-30, 1e308: the reader's range
@pytest.mark.parametrize("method", ["refined", "conventional"])
def test_a_light_intensity_that_does_not_fit_the_textures_names_session_json(make_session, cli, intensity,
                                                                             median, method):
    """fuzz2: light_intensity 1e-30 gave albedos of 1e35 (exit 0), 1e308 "radiosity did not converge"
    naming no file; now one line naming session.json and the median albedo it implies."""
    import json
    s = make_session(lights=(0, 5))
    manifest = s.root / "session.json"
    m = json.loads(manifest.read_text())
    m["rig"]["light_intensity"] = intensity
    manifest.write_text(json.dumps(m))
    code, _, err = cli(["estimate", str(s.root), "--method", method])
    line = one_line_error(code, err, str(manifest), "light_intensity", "median albedo would be", command="estimate")
    assert median in line
    assert not (s.root / "results").exists()


def test_info_checks_the_result_maps_values(make_session, cli):
    """fuzz2: `info` validated the folder but not its maps; a negated albedo now fails it, naming the file."""
    import numpy as np
    s = make_session(lights=(0,))
    s.maps("results").write(albedo=np.full((s.height, s.width, 3), -0.5, np.float32))
    code, _, err = cli(["info", str(s.root)])
    one_line_error(code, err, str(s.root / "results" / "albedo.exr"), "reflectance is not negative", command="info")
    s.maps("results").write(albedo=np.full((s.height, s.width, 3), 0.5, np.float32))
    assert cli(["info", str(s.root)]).code == 0


@pytest.mark.parametrize("argv, says", [
    (["--faults", "hold@1"], "the simulated scanner and the simulated mover cannot inject 'hold'"),
    (["--faults", "alarm:1@2", "--scanner", "serial:/dev/null-none", "--mover", "serial:/dev/null-none"],
     "only simulated devices take faults")])
def test_scan_refuses_a_fault_plan_its_devices_cannot_inject(tmp_path, cli, argv, says):
    """A fault no device of the scan injects was ignored silently; now refused before anything is written."""
    scanner = [] if "--scanner" in argv else ["--scanner", "sim"]       # an option is given once (fuzz12)
    args = ["scan", *scanner, "--out", str(tmp_path / "s"), "--size", "32x16", "--lights", "26", *argv]
    code, _, err = cli(args)
    one_line_error(code, err, says, command="scan")
    assert not (tmp_path / "s").exists()


def _mesh_file(path: Path, vertices: list[tuple[float, float, float]], faces: list[tuple[int, int, int]]) -> Path:
    lines = [f"v {x} {y} {z}" for x, y, z in vertices] + [f"f {a} {b} {c}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def _box(path: Path, half: float) -> Path:
    import trimesh
    trimesh.creation.box((2 * half,) * 3).export(path)
    return path


@pytest.mark.parametrize("command", ["simulate", "scan"])
@pytest.mark.parametrize("mesh, says", [
    (lambda d: _box(d / "hall.obj", 2500.0), "fit inside the head"),          # camera and lights inside it
    (lambda d: _mesh_file(d / "speck.obj", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(1, 2, 3)]), "sees no surface"),
    (lambda d: _mesh_file(d / "flat.obj", [(0, 0, 0)] * 3, [(1, 2, 3)]), "sees no surface"),
])
def test_a_mesh_the_head_cannot_scan_is_refused_before_writing(tmp_path, cli, command, mesh, says):
    """A 5 m box was simulated from inside (exit 0, 100 % valid); a mesh the camera misses wrote 60 textures
    and then failed on its own range.exr (simulate), or wrote that session with exit 0 (scan)."""
    path = mesh(tmp_path)
    out = tmp_path / "out"
    argv = ([*SIM[:1], str(path), *SIM[2:]] if command == "simulate"
            else ["scan", "--scanner", f"sim:{path}", "--size", "16x8", "--lights", "1"])
    code, _, err = cli([*argv, "--out", str(out)])
    one_line_error(code, err, path.name, says, command=command)
    assert not out.exists()


@pytest.mark.parametrize("option, value", [("--noise", "1e308"), ("--noise", "2.5"), ("--range-noise", "1000"),
                                           ("--range-noise", "1e308")])
def test_simulate_refuses_noise_that_drowns_the_signal(tmp_path, cli, option, value):
    """--noise 1e308 wrote infinite textures with exit 0; --range-noise 1000 wrote the whole session and then
    refused its range.exr (points behind the camera), naming a file instead of the option."""
    out = tmp_path / "new"
    code, _, err = cli([*SIM, "--out", str(out), option, value])
    one_line_error(code, err, option, command="simulate")
    assert not out.exists()


@pytest.mark.parametrize("command", [["scan", "--scanner", "sim", "--size", "32x16", "--lights", "26"],
                                     ["emulate", "mover"]])
@pytest.mark.parametrize("plan", ["silence@-1", "silence@0", "corrupt@1.-2", "corrupt@1.2.3"])
def test_a_fault_at_a_position_that_never_comes_is_refused(tmp_path, cli, command, plan):
    """silence@-1 (moves and revolutions count from 1) was never injected: the scan ended with exit 0."""
    out = tmp_path / "s"
    argv = [*command, "--faults", plan] + (["--out", str(out)] if command[0] == "scan" else [])
    code, _, err = cli(argv)
    one_line_error(code, err, plan, "from 1", command=command[0])
    assert not out.exists()


REPORT = ["report", "--objects", "sphere", "--size", "16x8", "--no-sweep"]


def test_report_never_writes_into_a_users_folder(tmp_path, cli):
    """report deleted DIR/sessions/sphere (a user's session there) and wrote over DIR/report.html without a word."""
    out = tmp_path / "mine"
    (out / "sessions" / "sphere").mkdir(parents=True)
    (out / "sessions" / "sphere" / "notes.txt").write_text("my notes")
    for extra in ([], ["--replace"]):
        code, _, err = cli([*REPORT, "--out", str(out), *extra])
        one_line_error(code, err, str(out), "no report.json", command="report")
        assert tree(out) == {"sessions/sphere/notes.txt": b"my notes"}


def test_report_writes_over_its_own_report_only_with_replace(tmp_path, cli):
    out = tmp_path / "r"
    assert cli([*REPORT, "--out", str(out)]).code == 0
    before = tree(out)
    code, _, err = cli([*REPORT, "--out", str(out)])
    one_line_error(code, err, str(out), "--replace", command="report")
    assert tree(out) == before
    assert cli([*REPORT, "--out", str(out), "--replace"]).code == 0


@pytest.mark.parametrize("seed", ["-1", "1e3", "4294967296"])
def test_report_refuses_a_bad_seed(tmp_path, cli, seed):
    """--seed -1 ended in a traceback from numpy (ValueError: expected non-negative integer), exit 1."""
    code, _, err = cli([*REPORT, "--out", str(tmp_path / "r"), "--seed", seed])
    one_line_error(code, err, "--seed", command="report")
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("size", ["abc", "2x2", "8x"])
def test_gui_refuses_a_bad_size_before_a_window_opens(make_session, cli, monkeypatch, tmp_path, size):
    """--size abc ended in a traceback (ValueError from app.main), 2x2 was ignored (the screenshot made)."""
    monkeypatch.setenv("QT_QPA_PLATFORM", "offscreen")
    s = make_session(lights=(0,))
    code, _, err = cli(["gui", "--size", size, "--session", str(s.root), "--screenshot", str(tmp_path / "x.png")])
    one_line_error(code, err, "--size", command="gui")


@pytest.mark.parametrize("name", ["selection/diffuse_coverage.png", "cache/x.png", "textures/light_00.png"])
def test_gui_screenshot_never_writes_over_a_session_file(make_session, cli, monkeypatch, name):
    """--screenshot s/selection/diffuse_coverage.png wrote the window over the session's own picture."""
    monkeypatch.setenv("QT_QPA_PLATFORM", "offscreen")
    s = make_session(lights=(0,))
    target = s.root / name
    target.parent.mkdir(exist_ok=True)
    target.write_bytes(b"the session's own")
    code, _, err = cli(["gui", "--session", str(s.root), "--screenshot", str(target)])
    one_line_error(code, err, "--screenshot", name.split("/")[0] + "/", command="gui")
    assert target.read_bytes() == b"the session's own"
