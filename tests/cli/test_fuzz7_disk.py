"""fuzz7: a disk that stops taking data in the middle of a file, and signals other than Ctrl-C.

A full disk (or a file-size limit) is made portable with ``RLIMIT_FSIZE``: past the limit every
``write`` of the process fails (EFBIG) as on a full disk, without a mount or root.  ``SIGXFSZ``
is ignored in the child, so the write returns an error instead of killing the process.
"""

from __future__ import annotations

import resource
import signal
import subprocess
import sys
from pathlib import Path

import OpenImageIO as oiio
import pytest

from tests.cli.conftest import REFLECTSCAN, ROOT, Ran
from tests.cli.test_bad_input import one_line_error


def run_limited(limit: int, *argv: str, cwd: Path = ROOT) -> Ran:
    """Run ``argv`` with every file it writes limited to ``limit`` bytes."""
    def limit_files() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    r = subprocess.run(list(argv), cwd=cwd, preexec_fn=limit_files, capture_output=True, text=True, timeout=300)
    return Ran(r.returncode, r.stdout, r.stderr)


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob(".tmp-*"))


@pytest.mark.parametrize("suffix", [".png", ".exr"])
def test_a_render_cut_short_by_the_disk_is_refused_and_leaves_no_file(session_copy, tmp_path, suffix):
    """libpng logged "could only write 3935/8192 bytes" but OpenImageIO's write_image still said True:
    render printed "wrote r.png" with exit 0, and r.png was a truncated file no viewer opens."""
    out = tmp_path / f"r{suffix}"
    r = run_limited(3000, *REFLECTSCAN, "render", str(session_copy), "--light", "0,0,200", "--size", "512x512",
                    "--out", str(out))
    one_line_error(r.code, r.err, str(out), "write", command="render")
    assert not out.exists() and leftovers(tmp_path) == []


def test_an_image_write_cut_short_raises_naming_the_target(tmp_path):
    """The image writer itself (every map, texture and preview goes through it) raises OSError naming the
    file it was asked for, never its temporary, and keeps an older file whole."""
    target = tmp_path / "map.png"
    code = ("import numpy as np, sys\n"
            "from core.session import images\n"
            "img = np.random.default_rng(0).integers(0, 255, (512, 512, 3), dtype=np.uint8)\n"
            "try:\n"
            f"    images.write_png({str(target)!r}, img)\n"
            "except OSError as e:\n"
            "    print(e.filename, e.strerror, file=sys.stderr); sys.exit(3)\n")
    target.write_bytes(b"old")
    r = run_limited(4000, sys.executable, "-c", code)
    assert r.code == 3, r.err
    assert r.err.split()[0] == str(target) and "write failed" in r.err and ".tmp-" not in r.err, r.err
    assert target.read_bytes() == b"old" and leftovers(tmp_path) == []
    r = run_limited(10 ** 8, sys.executable, "-c", code)          # with room: written and readable
    assert r.code == 0, r.err
    assert oiio.ImageInput.open(str(target)).spec().width == 512


# ------------------------------------------------------------------ SIGTERM and SIGHUP
def _signal_after_progress(argv: list[str], sig: int, word: str, preexec=None) -> tuple[int, str]:
    """Start ``argv``, send ``sig`` once a progress line holding ``word`` appears; (exit code, stderr).

    The child starts with SIGHUP at its default action unless ``preexec`` says otherwise: a suite run under
    ``nohup`` hands every child an ignored SIGHUP, which the command rightly keeps (the test below)."""
    p = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         preexec_fn=preexec or (lambda: signal.signal(signal.SIGHUP, signal.SIG_DFL)))
    with p, p.stderr as stream:
        seen = []
        for line in stream:
            seen.append(line)
            if word in line:
                p.send_signal(sig)
                break
        rest = stream.read()
        return p.wait(timeout=120), "".join(seen) + rest


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_kill_or_a_closed_terminal_ends_a_scan_in_one_line_and_resume_completes(tmp_path, cli_process, sig):
    """SIGTERM (kill, a service manager) and SIGHUP (the terminal closed) killed the process without a
    word (exit -15, -1) and without the clean-ups Ctrl-C runs; now they end as Ctrl-C does, exit 128 + N."""
    out = tmp_path / "scan"
    args = ["scan", "--scanner", "sim:sphere", "--size", "16x8", "--lights", "1,2,3,44", "--column-period", "0.03",
            "--out", str(out)]
    code, err = _signal_after_progress([*REFLECTSCAN, *args], sig, "texture of light 2")
    assert code == 128 + sig, err
    last = err.strip().splitlines()[-1]
    assert last == f"reflectscan scan: terminated by {signal.Signals(sig).name}; completed files are kept", err
    assert "Traceback" not in err and leftovers(out) == []
    r = cli_process(*args, "--resume", timeout=300)
    assert r.code == 0, r.err
    assert cli_process("info", str(out)).code == 0


def test_an_ignored_sighup_stays_ignored(tmp_path):
    """Under ``nohup`` SIGHUP is ignored: the command must not take it back and stop when the terminal closes."""
    out = tmp_path / "s"
    code, err = _signal_after_progress([*REFLECTSCAN, "simulate", "sphere", "--size", "32x16", "--out", str(out)],
                                       signal.SIGHUP, "range scan",
                                       preexec=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN))
    assert code == 0, err
    assert "terminated" not in err and (out / "session.json").is_file()


# ------------------------------------------------------------------ exports of many files
@pytest.mark.parametrize("fmt", ["obj", "ply", "glb"])
def test_an_export_cut_short_leaves_none_of_its_files(session_copy, tmp_path, fmt):
    """The OBJ export is 13 files: the disk filled at the .obj and the .mtl and 11 maps stayed, so the rerun
    was refused ("e.mtl already exists") until the user deleted them by hand; a Python write said only
    "File too large", naming no file."""
    out = tmp_path / "exp" / f"e.{fmt}"
    r = run_limited(2000, *REFLECTSCAN, "export", str(session_copy), "--format", fmt, "--out", str(out))
    line = one_line_error(r.code, r.err, str(out.parent), "cannot write", command="export")
    assert ".tmp-" not in line
    assert not out.parent.exists()      # nor the folder it made for them (fuzz12)
    r = run_limited(10 ** 8, *REFLECTSCAN, "export", str(session_copy), "--format", fmt, "--out", str(out))
    assert r.code == 0, r.err


def test_a_replacing_export_cut_short_keeps_the_earlier_export_whole(session_copy, tmp_path):
    folder = tmp_path / "exp"
    out = folder / "e.obj"
    argv = [*REFLECTSCAN, "export", str(session_copy), "--format", "obj", "--out", str(out), "--replace"]
    assert run_limited(10 ** 8, *argv).code == 0
    (folder / "e_mask.png").chmod(0o600)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    r = run_limited(2000, *argv)
    assert r.code == 2, r.err
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    assert run_limited(10 ** 8, *argv).code == 0
    assert (folder / "e_mask.png").stat().st_mode & 0o777 == 0o600      # a replaced file keeps its mode
    assert sorted(p.name for p in folder.iterdir()) == sorted(before)


def test_a_report_cut_short_by_the_disk_leaves_no_half_page(session_copy, tmp_path):
    """report.html (300 kB) was written in place: a full disk left a truncated page and said only "File too
    large"; now it is written atomically and the message names it."""
    out = tmp_path / "rep"
    r = run_limited(200_000, *REFLECTSCAN, "report", "--objects", "", "--no-sweep", "--reference", str(session_copy),
                    "--out", str(out))
    one_line_error(r.code, r.err, str(out / "report.html"), command="report")
    assert not (out / "report.html").exists() and leftovers(out) == []


def _enospc(path=None) -> OSError:
    import errno
    import os
    if path is None:                                   # os.write and os.pwrite name no file
        return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    return OSError(errno.ENOSPC, f"cannot write: {os.strerror(errno.ENOSPC)}", str(path))


def test_a_full_disk_in_the_results_names_the_results_folder_and_keeps_the_old(session_copy, cli, monkeypatch):
    """The message named the hidden ``.tmp-results-x8k2/albedo.exr``, a file the user never sees."""
    from core.session import images
    old = (session_copy / "results" / "albedo.exr").read_bytes()
    real = images.write_exr
    monkeypatch.setattr(images, "write_exr", lambda path, *a, **k: (_ for _ in ()).throw(_enospc(path))
                        if Path(path).name == "specular.exr" else real(path, *a, **k))
    code, _, err = cli(["estimate", str(session_copy), "--method", "conventional"])
    line = one_line_error(code, err, str(session_copy / "results" / "specular.exr"), "No space left",
                          command="estimate")
    assert ".tmp-" not in line
    assert (session_copy / "results" / "albedo.exr").read_bytes() == old
    assert leftovers(session_copy) == []


def test_a_full_disk_when_the_lock_is_taken_does_not_name_nothing(session_copy, cli, monkeypatch):
    """Writing the holder's line into the lock file failed first on a full disk: "error: No space left on
    device", naming no file. The line is a courtesy; the writer goes on and reports the file it cannot write."""
    from core.session import lock
    monkeypatch.setattr(lock.os, "pwrite", lambda *a: (_ for _ in ()).throw(_enospc()))
    code, _, err = cli(["estimate", str(session_copy), "--method", "conventional"])
    assert code == 0, err


@pytest.mark.parametrize("suffix", [".exr", ".tif", ".png"])
def test_the_read_back_finds_a_file_cut_in_its_last_bytes(tmp_path, suffix):
    """What a short write in the last buffer leaves (reported by no writer): the read-back must see it."""
    import numpy as np

    from core.session import images
    path = tmp_path / f"m{suffix}"
    img = np.random.default_rng(1).random((300, 64, 3)).astype(np.float32)
    if suffix == ".png":
        images.write_png(path, (img * 255).astype(np.uint8))
    else:
        (images.write_exr if suffix == ".exr" else images.write_float)(path, img, *(("RGB",) if suffix == ".exr"
                                                                                    else ()))
    assert images._unreadable(path) == ""
    data = path.read_bytes()
    path.write_bytes(data[:len(data) * 9 // 10])
    assert images._unreadable(path) != ""
