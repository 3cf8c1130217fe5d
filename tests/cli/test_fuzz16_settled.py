"""fuzz16: what round 14 left: a killed texture replaced before the next writer, and a hard link made mid-estimate.

The record of a texture being written (``textures/.pending-texture.json``) named only the file: whatever stood
there at the next writer was listed as the capture.  It now holds the file's SHA-256, taken before the rename.
``estimate`` refused an input whose ctime changed while it read it; a hard link (a backup by ``cp -l``,
``rsync --link-dest``) changes the ctime alone, the bytes staying: such a file is now digested again instead.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from core.session import images
from tests.cli.conftest import killed_after_rename
from tests.cli.test_bad_input import one_line_error

SCAN = ["scan", "--scanner", "sim:sphere", "--size", "16x8"]
PENDING = ".pending-texture.json"


def listed(out: Path) -> dict[int, str]:
    return {e["light"]: e["file"] for e in json.loads((out / "session.json").read_text())["textures"]}


def test_a_killed_texture_replaced_before_the_resume_is_kept_unlisted_not_adopted(tmp_path, cli):
    """A valid texture of the right size, but not the capture (here: light 0's copied over it)."""
    out = tmp_path / "s"
    killed_after_rename("atomic", "light_05.exr", [*SCAN, "--out", str(out), "--lights", "0,5"])
    record = json.loads((out / "textures" / PENDING).read_text())
    assert record["file"] == "textures/light_05.exr" and len(record["sha256"]) == 64
    other = out / "textures" / "light_05.exr"
    shutil.copyfile(out / "textures" / "light_00.exr", other)
    copied = other.read_bytes()
    ran = cli([*SCAN, "--out", str(out), "--lights", "0,5", "--resume"])
    assert ran.code == 0, ran.err
    warning = [line for line in ran.err.splitlines() if line.startswith("warning:")]
    assert len(warning) == 1 and str(other) in warning[0] and "SHA-256 differs" in warning[0], ran.err
    assert listed(out) == {0: "textures/light_00.exr", 5: "textures/light_05-1.exr"}
    assert other.read_bytes() == copied           # the user's file stays, unlisted
    assert not (out / "textures" / PENDING).exists()


def test_the_killed_texture_itself_is_still_adopted_by_its_digest(tmp_path, cli):
    out = tmp_path / "s"
    killed_after_rename("atomic", "light_05.exr", [*SCAN, "--out", str(out), "--lights", "0,5"])
    ran = cli([*SCAN, "--out", str(out), "--lights", "0,5", "--resume"])
    assert ran.code == 0 and "is now listed" in ran.err, ran.err
    assert listed(out) == {0: "textures/light_00.exr", 5: "textures/light_05.exr"}


def test_a_record_without_a_digest_keeps_its_file_unlisted(tmp_path, cli):
    """An older version's record (no ``sha256``): its file cannot be told from another, so it is not listed."""
    out = tmp_path / "s"
    killed_after_rename("atomic", "light_05.exr", [*SCAN, "--out", str(out), "--lights", "0,5"])
    mark = out / "textures" / PENDING
    mark.write_text(json.dumps({"light": 5, "file": "textures/light_05.exr"}))
    ran = cli([*SCAN, "--out", str(out), "--lights", "0,5", "--resume"])
    assert ran.code == 0, ran.err
    assert "without its digest" in ran.err and "kept, unlisted" in ran.err, ran.err
    assert listed(out) == {0: "textures/light_00.exr", 5: "textures/light_05-1.exr"}
    assert (out / "textures" / "light_05.exr").is_file()


def test_a_fifo_where_the_killed_texture_was_is_named_without_blocking(tmp_path, cli):
    out = tmp_path / "s"
    killed_after_rename("atomic", "light_05.exr", [*SCAN, "--out", str(out), "--lights", "0,5"])
    fifo = out / "textures" / "light_05.exr"
    fifo.unlink()
    os.mkfifo(fifo)
    ran = cli([*SCAN, "--out", str(out), "--lights", "0,5", "--resume"])
    assert ran.code == 0 and "is not a regular file" in ran.err, ran.err
    assert listed(out)[5] == "textures/light_05-1.exr"


def _linking_while_read(monkeypatch, texture: Path, backup: Path, change=None) -> None:
    """Make a hard link of ``texture`` (and run ``change``) once the estimation has read its pixels."""
    real = images.read_channels

    def read_channels(path, *a, **k):
        pixels = real(path, *a, **k)
        if Path(path) == texture and not backup.exists():
            os.link(texture, backup)
            if change:
                change()
        return pixels

    monkeypatch.setattr(images, "read_channels", read_channels)


def test_a_hard_link_made_while_estimate_reads_a_texture_is_not_a_change(session_copy, cli, monkeypatch, tmp_path):
    texture = session_copy / "textures" / "light_05.exr"
    backup = tmp_path / "backup.exr"
    before = texture.stat().st_ctime_ns
    _linking_while_read(monkeypatch, texture, backup)
    ran = cli(["estimate", str(session_copy), "--results", "again"])
    assert ran.code == 0, ran.err
    assert backup.stat().st_ino == texture.stat().st_ino and texture.stat().st_ctime_ns != before
    assert (session_copy / "again" / "albedo.exr").is_file()


def test_a_texture_rewritten_in_place_with_its_mtime_put_back_is_still_refused(session_copy, cli, monkeypatch,
                                                                                tmp_path):
    """The ctime alone changed here too, but the bytes did: digested again, the file is named."""
    texture = session_copy / "textures" / "light_05.exr"
    st = texture.stat()

    def flip_last_byte() -> None:
        with open(texture, "r+b") as f:
            f.seek(-1, os.SEEK_END)
            last = f.read(1)
            f.seek(-1, os.SEEK_END)
            f.write(bytes([last[0] ^ 0xFF]))
        os.utime(texture, ns=(st.st_atime_ns, st.st_mtime_ns))

    _linking_while_read(monkeypatch, texture, tmp_path / "backup.exr", flip_last_byte)
    code, _, err = cli(["estimate", str(session_copy), "--results", "again"])
    one_line_error(code, err, str(texture), "changed while the estimation read it", command="estimate")
    assert not (session_copy / "again").exists()
