"""fuzz11: the command line's own streams as bad input: a broken pipe, a full disk, a closed descriptor.

``reflectscan estimate DIR 2>&1 | head -1`` ended the estimation at its second progress line (exit 1, no
results, no word); with stdout broken a finished command said ``error: Broken pipe``, naming nothing.
Output that cannot be written is now dropped, the work is done, and one line names the stream (exit 2).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from tests.cli.conftest import REFLECTSCAN, ROOT


def _run_into_broken_pipe(args: list[str], which: str) -> tuple[int, str]:
    """Run the command with ``which`` ("stdout", "stderr" or "both") a pipe nobody reads; returns
    (exit code, what the other stream received)."""
    read, write = os.pipe()
    os.close(read)
    try:
        kw = {"stdout": write if which in ("stdout", "both") else subprocess.PIPE,
              "stderr": write if which in ("stderr", "both") else subprocess.PIPE}
        r = subprocess.run([*REFLECTSCAN, *args], cwd=ROOT, timeout=120, **kw)
    finally:
        os.close(write)
    other = r.stderr if which == "stdout" else r.stdout
    return r.returncode, (other or b"").decode()


def test_an_estimate_whose_stderr_is_a_broken_pipe_still_writes_its_results(session_copy):
    shutil.rmtree(session_copy / "results")
    code, out = _run_into_broken_pipe(["estimate", str(session_copy)], "stderr")
    assert code == 2, out
    assert (session_copy / "results" / "albedo.exr").is_file()
    assert f"wrote {session_copy / 'results'}" in out


def test_a_broken_stdout_is_named_once_after_the_work(session_copy):
    code, err = _run_into_broken_pipe(["estimate", str(session_copy), "--results", "again"], "stdout")
    lines = [ln for ln in err.splitlines() if ": error: " in ln]
    assert code == 2 and "Traceback" not in err, err
    assert lines == ["reflectscan estimate: error: stdout: Broken pipe: the rest of the output was dropped "
                     "(the command's work is done)"]
    assert (session_copy / "again" / "albedo.exr").is_file()


def test_both_streams_broken_still_finish_the_work(session_copy):
    code, _ = _run_into_broken_pipe(["estimate", str(session_copy), "--results", "again"], "both")
    assert code == 2
    assert (session_copy / "again" / "albedo.exr").is_file()


def test_a_stdout_on_a_full_disk_is_named(session_copy):
    with open("/dev/full", "w") as full:
        r = subprocess.run([*REFLECTSCAN, "info", str(session_copy)], cwd=ROOT, stdout=full, stderr=subprocess.PIPE,
                           text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip() == ("reflectscan info: error: stdout: No space left on device: the rest of the output "
                                "was dropped (the command's work is done)")


def test_a_closed_stdout_is_not_handed_to_the_first_file_opened(session_copy, tmp_path):
    """With descriptor 1 closed the first file opened took its number: anything written to stdout (a native
    library's message, a child process) would have gone into that file of the session."""
    probe = ("import os, sys\n"
             "from reflectscan import cli\n"
             "code = cli.main(['info', sys.argv[1]])\n"
             "fd = os.open(sys.argv[2], os.O_WRONLY | os.O_CREAT)\n"
             "os.write(2, f'{code} {fd}'.encode())\n")
    r = subprocess.run([REFLECTSCAN[0], "-c", probe, str(session_copy), str(tmp_path / "f")], cwd=ROOT,
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=120,
                       preexec_fn=lambda: os.close(1))
    code, fd = r.stderr.split()[-2:]
    assert code == "0" and int(fd) > 2, r.stderr


def test_a_warning_naming_a_file_with_a_line_break_is_one_escaped_line(session_copy, tmp_path):
    """The damaged-cache note went through Python's last-resort logging: a folder named across two lines
    printed two lines, the second looking like a line of its own; now one line, as error lines are (ASCII
    white space made one space, other controls escaped)."""
    folder = Path(shutil.move(session_copy, tmp_path / "cup\nreflectscan estimate: error: fake"))
    (folder / "cache" / "formfactors.npz").write_bytes(b"not a zip")
    r = subprocess.run([*REFLECTSCAN, "estimate", str(folder), "--results", "again"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    notes = [ln for ln in r.stderr.splitlines() if "damaged cache file" in ln]
    assert notes == [f"note: {tmp_path}/cup reflectscan estimate: error: fake/cache/formfactors.npz: "
                     "damaged cache file, rebuilt"]
    assert not any(ln.startswith("reflectscan estimate: error") for ln in r.stderr.splitlines())


def test_utf8_names_work_under_a_locale_of_another_encoding(session_copy, tmp_path):
    """LC_ALL=C without Python's UTF-8 mode decodes a name's bytes as ASCII with escapes: 'é' became two
    escaped bytes, refused as 'not valid UTF-8' up front; OpenImageIO, the OBJ's material lines and every
    JSON file written took them for two characters (a traceback)."""
    folder = Path(shutil.copytree(session_copy, tmp_path / "caf\u00e9" / "s"))
    env = {**os.environ, "LC_ALL": "C", "LANG": "C", "PYTHONUTF8": "0", "PYTHONCOERCECLOCALE": "0"}
    for args in (["estimate", str(folder), "--results", "r\u00e9s"],
                 ["residuals", str(folder), "--results", "r\u00e9s"],
                 ["export", str(folder), "--results", "r\u00e9s", "--format", "obj",
                  "--out", str(folder.parent / "\u00e9.obj")],
                 ["render", str(folder), "--results", "r\u00e9s", "--light", "0,0,200", "--size", "16x16",
                  "--out", str(folder.parent / "\u00e9.png")],
                 ["info", str(folder)]):
        r = subprocess.run([*REFLECTSCAN, *args], cwd=ROOT, env=env, capture_output=True, timeout=120)
        assert r.returncode == 0, (args, r.stderr.decode(errors="replace")[-400:])
    assert (folder / "r\u00e9s" / "albedo.exr").is_file() and (folder / "r\u00e9s" / "residuals.json").is_file()
    assert "map_Kd \u00e9_albedo.png" in (folder.parent / "\u00e9.mtl").read_text(encoding="utf-8")
    assert (folder.parent / "\u00e9.png").is_file()


def test_a_glb_export_does_not_go_through_the_systems_temporary_folder(session_copy, tmp_path):
    """The glTF's PNGs were written into $TMPDIR: one whose name is not UTF-8 refused the export naming a
    temporary file of it ('.../t\\udcff/tmpXXXX/t.png: its name is not valid UTF-8 ... rename it')."""
    odd = os.fsdecode(bytes(tmp_path) + b"/t\xff")
    os.mkdir(odd)
    r = subprocess.run([*REFLECTSCAN, "export", str(session_copy), "--format", "glb", "--out", str(tmp_path / "m.glb")],
                       cwd=ROOT, env={**os.environ, "TMPDIR": odd}, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "m.glb").read_bytes()[:4] == b"glTF"
    assert os.listdir(odd) == [] and sorted(os.listdir(tmp_path)) == sorted(["m.glb", "sphere", os.path.basename(odd)])
