"""fuzz14: a texture a SIGKILL left unlisted, between its rename and its manifest entry.

``scan`` renames each texture into place, then rewrites ``session.json``.  A kill between the two left the texture
unlisted, and ``scan --resume`` captured the light again as ``light_NN-1.exr`` beside it.  The pair is now
announced in ``textures/.pending-texture.json`` and the next writer lists the texture (``core.session.capture``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from tests.cli.conftest import killed_after_rename
from tests.cli.test_bad_input import one_line_error

SCAN = ["scan", "--scanner", "sim:sphere", "--size", "16x8"]


def kill_at(name: str, *argv: str) -> None:
    """``reflectscan argv`` killed right after an atomic write's rename onto a name starting with ``name``."""
    killed_after_rename("atomic", name, argv)


def listed(out: Path) -> dict[int, str]:
    return {e["light"]: e["file"] for e in json.loads((out / "session.json").read_text())["textures"]}


def test_a_texture_killed_before_its_entry_is_listed_by_the_resume_not_captured_again(tmp_path, cli):
    out = tmp_path / "s"
    kill_at("light_05.exr", *SCAN, "--out", str(out), "--lights", "0,5,20")
    assert listed(out) == {0: "textures/light_00.exr"}      # the state the kill left: light 5 whole, unlisted
    assert (out / "textures" / ".pending-texture.json").is_file()
    killed = (out / "textures" / "light_05.exr").read_bytes()
    ran = cli([*SCAN, "--out", str(out), "--lights", "0,5,20", "--resume"])
    assert ran.code == 0, ran.err
    assert "light 5's texture, which a stopped scan wrote before listing it, is now listed" in ran.err
    assert listed(out) == {0: "textures/light_00.exr", 5: "textures/light_05.exr", 20: "textures/light_20.exr"}
    assert sorted(p.name for p in (out / "textures").iterdir()) == ["light_00.exr", "light_05.exr", "light_20.exr"]
    assert (out / "textures" / "light_05.exr").read_bytes() == killed     # adopted, not captured again
    assert cli(["info", str(out)]).code == 0


def test_a_kill_before_the_textures_rename_leaves_only_the_record_which_goes(tmp_path, cli):
    """The kill came once the record was written, while the texture was not yet in place: the next writer drops
    the record, and the resume captures the light under its own name."""
    out = tmp_path / "s"
    kill_at(".pending-texture.json", *SCAN, "--out", str(out), "--lights", "0,5")
    assert listed(out) == {} and not (out / "textures" / "light_00.exr").exists()
    ran = cli([*SCAN, "--out", str(out), "--lights", "0,5", "--resume"])
    assert ran.code == 0, ran.err
    assert "note:" not in ran.err and "warning:" not in ran.err
    assert listed(out) == {0: "textures/light_00.exr", 5: "textures/light_05.exr"}
    assert sorted(p.name for p in (out / "textures").iterdir()) == ["light_00.exr", "light_05.exr"]


def test_a_killed_texture_that_does_not_read_is_kept_and_named_in_one_line(tmp_path, cli):
    """The file the record names is there but breaks the contract (here: another size): it is not listed, it is
    kept (never deleted), one ``warning:`` line names it, and the light is captured beside it."""
    out = tmp_path / "s"
    kill_at("light_05.exr", *SCAN, "--out", str(out), "--lights", "0,5")
    bad = out / "textures" / "light_05.exr"
    img = oiio.ImageBuf(oiio.ImageSpec(4, 4, 3, oiio.FLOAT))
    img.set_pixels(oiio.ROI(0, 4, 0, 4, 0, 1, 0, 3), np.ones((4, 4, 3), np.float32))
    assert img.write(str(bad))
    ran = cli([*SCAN, "--out", str(out), "--lights", "0,5", "--resume"])
    assert ran.code == 0, ran.err
    warning = [line for line in ran.err.splitlines() if line.startswith("warning:")]
    assert len(warning) == 1 and str(bad) in warning[0] and "kept, unlisted" in warning[0], ran.err
    assert listed(out) == {0: "textures/light_00.exr", 5: "textures/light_05-1.exr"}
    assert bad.is_file()


def test_a_stray_unlisted_texture_without_the_record_is_not_taken_for_a_capture(tmp_path, cli):
    """Another lab's ``light_05.exr`` beside the session (no record names it) is left alone, as before."""
    out = tmp_path / "s"
    assert cli([*SCAN, "--out", str(out), "--lights", "0,5"]).code == 0
    entries = json.loads((out / "session.json").read_text())
    entries["textures"] = [e for e in entries["textures"] if e["light"] == 0]
    (out / "session.json").write_text(json.dumps(entries))
    ran = cli([*SCAN, "--out", str(out), "--lights", "0,5", "--resume"])
    assert ran.code == 0, ran.err
    assert listed(out) == {0: "textures/light_00.exr", 5: "textures/light_05-1.exr"}


def test_compare_killed_between_its_two_files_is_completed_by_the_next_writer(session_copy, cli):
    """``compare --replace`` killed after ``c.exr`` went in: the new map stood beside the old preview for good.
    The next writer (here ``compare`` of another pair) puts the new preview in place; nothing hidden stays."""
    compare = ["compare", str(session_copy), "results", "ground_truth"]
    assert cli([*compare, "--out", "figs/c", "--scale", "1"]).code == 0
    old = {s: (session_copy / f"figs/c.{s}").read_bytes() for s in ("exr", "png")}
    kill_at("c.exr", *compare, "--out", "figs/c", "--scale", "1e-3", "--replace")
    figs = session_copy / "figs"
    assert (figs / "c.exr").read_bytes() == old["exr"]     # the same difference, and the kill left...
    assert (figs / "c.png").read_bytes() == old["png"]     # ...the new preview (another scale) in its stage
    assert (session_copy / ".pending-renames.json").is_file()
    ran = cli([*compare, "--out", "d"])
    assert ran.code == 0, ran.err
    assert (figs / "c.png").read_bytes() != old["png"]
    assert sorted(p.name for p in figs.iterdir()) == ["c.exr", "c.png"]
    assert not list(session_copy.glob(".pending-*")) and not list(session_copy.glob(".tmp-*"))


def test_compare_killed_before_its_record_leaves_no_half_pair_and_no_refusal(session_copy, cli):
    """A first ``compare`` killed with ``c.exr`` written, ``c.png`` not yet: ``c.exr`` alone stood there and the
    rerun was refused without ``--replace`` ("c.exr exists"); now only a hidden stage is left, and the rerun
    writes both."""
    compare = ["compare", str(session_copy), "results", "ground_truth", "--out", "c"]
    kill_at(".tmp-pair-", *compare)
    assert not (session_copy / "c.exr").exists() and not (session_copy / "c.png").exists()
    assert [p.name[:len(".tmp-pair-")] for p in session_copy.glob(".tmp-*")] == [".tmp-pair-"]
    ran = cli(compare)
    assert ran.code == 0, ran.err
    assert (session_copy / "c.exr").is_file() and (session_copy / "c.png").is_file()
    assert not list(session_copy.glob(".pending-*")) and not list(session_copy.glob(".tmp-*"))


@pytest.fixture
def mounted(monkeypatch, tmp_path_factory):
    """``mounted(*folders)``: those folders are mount points (a bind mount needs root; the check is the table)."""
    from core.session import atomic

    def mount(*folders: Path) -> None:
        table = tmp_path_factory.mktemp("proc") / "mountinfo"
        table.write_text("".join(f"36 35 98:0 / {str(f.resolve()).replace(' ', chr(92) + '040')} rw - ext4 x rw\n"
                                 for f in folders))
        monkeypatch.setattr(atomic, "MOUNTINFO", str(table))
    return mount


@pytest.mark.parametrize("command, folder", [(["estimate"], "results"), (["select", "--th1", "30"], "selection"),
                                             (["residuals"], "results/residuals")])
def test_a_folder_a_writer_replaces_that_is_a_mount_point_is_refused_before_the_work(session_copy, cli, mounted,
                                                                                     command, folder):
    """A bind-mounted ``results/``, ``selection/`` or ``residuals/``: the rename that publishes the new folder
    failed with "Device or resource busy" after the work (naming a hidden ``.old-`` path for the latter two)."""
    assert cli(["select", str(session_copy)]).code == 0 and cli(["residuals", str(session_copy)]).code == 0
    (session_copy / "selection.json").unlink()       # estimate takes every captured light
    target = session_copy / folder
    mounted(target)
    code, _, err = cli([command[0], str(session_copy), *command[1:]])
    one_line_error(code, err, str(target), "is a mount point", "unmount it", command=command[0])
    assert "%" not in err          # before any work: no progress line


def test_a_mount_point_with_a_space_in_its_name_is_recognised(tmp_path, mounted):
    from core.session.atomic import is_mount
    folder = tmp_path / "my results"
    folder.mkdir()
    assert not is_mount(folder)
    mounted(folder)
    assert is_mount(folder) and not is_mount(tmp_path)


def test_a_record_of_a_session_replaced_is_not_taken_for_a_capture_of_the_new_one(tmp_path, cli):
    """A killed ``simulate`` left light 5's texture and its record; ``simulate --replace`` made a new session
    there: the old object's texture is no capture of it, so the next writer must not list it."""
    out = tmp_path / "s"
    sim = ["simulate", "sphere", "--size", "16x8", "--lights", "0,5", "--out", str(out)]
    kill_at("light_05.exr", *sim)
    assert (out / "textures" / ".pending-texture.json").is_file()
    assert cli([*sim, "--replace", "--seed", "3"]).code == 0
    assert cli(["select", str(out)]).code == 0
    assert listed(out) == {0: "textures/light_00.exr", 5: "textures/light_05-1.exr"}
    assert not (out / "textures" / ".pending-texture.json").exists()
    assert (out / "textures" / "light_05.exr").is_file()      # kept, as any unlisted file


def test_a_save_as_onto_an_empty_mount_point_is_refused_before_copying(session_copy, tmp_path, mounted):
    """The window's *Save as* onto an empty USB stick's folder: the copy went into a stage beside it, then the
    rename onto the mount point failed ("Device or resource busy")."""
    from core.errors import InvalidInput
    from core.progress import run
    from core.session import copy_job
    usb = tmp_path / "usb"
    usb.mkdir()
    mounted(usb)
    with pytest.raises(InvalidInput, match=r"usb: is a mount point .* choose a new folder inside it"):
        run(copy_job(session_copy, usb))
    assert not list(tmp_path.glob(".tmp-*")) and not list(usb.iterdir())
    run(copy_job(session_copy, usb / "cup"))
    assert (usb / "cup" / "session.json").is_file()


def test_a_recorded_rename_that_cannot_be_done_is_one_warning_and_the_writer_goes_on(session_copy, cli):
    """A folder put where the killed compare's file goes: the next writer says so in one line and runs."""
    compare = ["compare", str(session_copy), "results", "ground_truth"]
    kill_at("c.exr", *compare, "--out", "c")
    (session_copy / "c.png").mkdir()
    (session_copy / "c.png" / "mine.txt").write_text("mine")
    ran = cli([*compare, "--out", "d"])
    assert ran.code == 0, ran.err
    warning = [x for x in ran.err.splitlines() if x.startswith("warning:")]
    assert len(warning) == 1 and "c.png" in warning[0] and "could not be put in place" in warning[0], ran.err
    assert (session_copy / "c.png" / "mine.txt").read_text() == "mine"
    assert not (session_copy / ".pending-renames.json").exists()


def test_a_first_compare_killed_in_a_users_folder_leaves_a_stage_the_next_removes(session_copy, cli):
    """A first ``compare --out figs/c`` killed with its first stage written left ``figs/.tmp-pair-PID-0.exr`` for
    good (no clean-up visits a folder of the user's).  The next compare into ``figs/`` removes that stage, and only
    that: a live writer's stage, another name of that shape and the user's own hidden files stay."""
    figs = session_copy / "figs"
    figs.mkdir()
    dead = subprocess.Popen(["true"])
    dead.wait()                                                      # a pid no process holds now
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        others = [f".tmp-pair-{live.pid}-0.exr", ".tmp-pair-notes.txt", f".tmp-pair-{dead.pid}-0.exr.bak", "a.exr"]
        for name in others:
            (figs / name).write_bytes(b"mine")
        (figs / f".tmp-pair-{dead.pid}-1.png").mkdir()              # a folder of that name: not ours
        compare = ["compare", str(session_copy), "results", "ground_truth", "--out", "figs/c"]
        kill_at(".tmp-pair-", *compare)
        kept = [*others, f".tmp-pair-{dead.pid}-1.png", "c.exr", "c.png"]
        stale = [p.name for p in figs.glob(".tmp-pair-*") if p.name not in kept]
        assert len(stale) == 1 and stale[0].endswith("-0.exr"), stale
        ran = cli([*compare, "--scale", "1"])
        assert ran.code == 0, ran.err
        assert sorted(p.name for p in figs.iterdir()) == sorted(kept)
        assert all((figs / name).read_bytes() == b"mine" for name in others)
    finally:
        live.kill()
        live.wait()
