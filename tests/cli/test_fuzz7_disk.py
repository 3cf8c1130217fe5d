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
