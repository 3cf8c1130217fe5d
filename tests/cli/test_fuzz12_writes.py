"""fuzz12: options given twice, and writes that span several names stopped midway.

argparse kept the last value of a repeated option: ``scan --lights 0 --lights 5`` captured light 5 alone and
``select --th1 10 --th1 30`` selected with 30 degrees, exit 0.  ``select`` wrote ``selection.json`` and then its
six pictures one by one: a stop or an error between them left the new selection beside the old pictures.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
from pathlib import Path

import pytest

from core.selection import coverage_plots
from core.session import swap
from core.session.lock import clean_stale
from tests.cli.test_bad_input import one_line_error

SCAN = ["scan", "--scanner", "sim:sphere", "--size", "16x8"]


@pytest.mark.parametrize("argv, named", [
    (["select", "{s}", "--th1", "10", "--th1", "30"], "--th1"),
    (["select", "{s}", "--th1=10", "--th1", "30"], "--th1"),
    (["select", "{s}", "--no-prune", "--no-prune"], "--no-prune"),
    (["estimate", "{s}", "--results", "r1", "--res", "r2"], "--results"),
    ([*SCAN, "--out", "{o}/n", "--lights", "0", "--lights", "5"], "--lights"),
    (["render", "{s}", "--light", "0,0,200", "--size", "16x16", "--out", "{o}/a.png", "--out", "{o}/b.png"],
     "--out"),
    (["simulate", "sphere", "--out", "{o}/n", "--size", "16x8", "--size", "32x16"], "--size"),
    (["compare", "{s}", "results", "ground_truth", "--scale", "1", "--scale", "2"], "--scale"),
])
def test_a_single_valued_option_given_twice_is_refused_naming_it(session_copy, tmp_path, cli, argv, named):
    before = sorted(p.relative_to(session_copy) for p in session_copy.rglob("*"))
    code, _, err = cli([a.format(s=session_copy, o=tmp_path) for a in argv])
    line = one_line_error(code, err, named, "given more than once")
    assert line.startswith(f"reflectscan {argv[0]}: error: argument {named}"), line
    assert sorted(p.relative_to(session_copy) for p in session_copy.rglob("*")) == before
    assert not (tmp_path / "n").exists() and not list(tmp_path.glob("*.png"))


def test_an_option_meant_to_repeat_still_repeats(tmp_path, cli):
    """``report --reference`` is ``append``: each one is a reference folder (here two that do not exist)."""
    code, _, err = cli(["report", "--out", str(tmp_path / "r"), "--reference", str(tmp_path / "a"),
                        "--reference", str(tmp_path / "b"), "--objects", "sphere", "--size", "16x8", "--no-sweep"])
    assert "given more than once" not in err
    one_line_error(code, err, str(tmp_path / "a"))


# ------------------------------------------------------------------ select stopped midway
def digests(root: Path) -> dict[str, str]:
    """SHA-256 of selection.json and of every file in selection/ (hidden ones too), by path."""
    files = [root / "selection.json", *sorted((root / "selection").iterdir())]
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


@pytest.fixture
def selected(session_copy: Path, cli) -> Path:
    """The sphere with a selection made at th1 30 (its pictures in selection/)."""
    assert cli(["select", str(session_copy), "--th1", "30"]).code == 0
    return session_copy


@pytest.mark.parametrize("stop, code", [(KeyboardInterrupt(), 130), (OSError(28, "No space left on device"), 2)])
def test_select_stopped_among_its_pictures_keeps_the_old_selection_and_its_pictures(selected, cli, monkeypatch,
                                                                                    stop, code):
    """The fifth picture (the diffuse curve) is where the write stops: a Ctrl-C, a full disk."""
    before = digests(selected)
    monkeypatch.setattr(coverage_plots, "write_curve", lambda *a, **k: (_ for _ in ()).throw(stop))
    ran = cli(["select", str(selected), "--th1", "40"])
    assert ran.code == code, ran.err
    assert digests(selected) == before
    assert json.loads((selected / "selection.json").read_text())["thresholds"]["th1_deg"] == 30.0
    assert not [p for p in selected.iterdir() if p.name.startswith((".tmp-", ".old-"))]


def test_a_sigterm_during_the_swap_waits_for_it_to_finish(selected, cli, monkeypatch):
    """SIGTERM comes at the first rename (``selection/`` moved aside): the renames complete, then the run ends
    with exit 143 and a new selection whose pictures are its own."""
    renames = []
    real = os.replace

    def replace(a, b):     # os.replace of every module: the pictures' atomic writes too
        if Path(b).name.startswith(".old-selection-"):
            os.kill(os.getpid(), signal.SIGTERM)
        renames.append(Path(b).name)
        real(a, b)

    monkeypatch.setattr(swap.os, "replace", replace)
    old = digests(selected)
    ran = cli(["select", str(selected), "--th1", "40"])
    assert ran.code == 143, ran.err
    assert renames[-3:] == [f".old-selection-{os.getpid()}", "selection", "selection.json"]
    new = digests(selected)
    assert json.loads((selected / "selection.json").read_text())["thresholds"]["th1_deg"] == 40.0
    assert new["selection/diffuse_coverage.png"] != old["selection/diffuse_coverage.png"]
    assert sorted(new) == sorted(old)


def test_a_selection_killed_between_its_renames_is_completed_by_the_next_writer(selected, cli):
    """SIGKILL after the pictures went into place, before selection.json: the pending JSON rides in
    ``selection/`` and the next writer's clean-up (under the lock) puts it in place."""
    pending = json.loads((selected / "selection.json").read_text()) | {"lights": [5]}
    (selected / "selection" / swap.PENDING).write_text(json.dumps(pending))
    (selected / f".old-selection-{os.getpid() + 1}").mkdir()
    clean_stale(selected)
    assert json.loads((selected / "selection.json").read_text())["lights"] == [5]
    assert sorted(p.name for p in (selected / "selection").iterdir()) == sorted(swap.PICTURES)
    assert not [p for p in selected.iterdir() if p.name.startswith((".tmp-", ".old-"))]


@pytest.mark.parametrize("put", ["notes", ".notes", "link"])
def test_select_refuses_a_pictures_folder_holding_a_users_file(selected, cli, tmp_path, put):
    """The pictures now replace ``selection/`` as a whole: a user's file in it would go with the old ones,
    and a link would be renamed, not written through."""
    folder = selected / "selection"
    if put == "link":
        target = tmp_path / "elsewhere"
        folder.rename(target)
        folder.symlink_to(target)
    else:
        (folder / put).write_text("mine")
    before = digests(selected)
    code, _, err = cli(["select", str(selected), "--th1", "40"])
    one_line_error(code, err, str(folder) if put == "link" else str(folder / put))
    assert digests(selected) == before


def test_the_windows_selection_without_pictures_retires_the_old_ones(selected):
    """The window writes selection.json alone: the pictures of the selection before it went with it."""
    from core.session import Session
    Session.open(selected).write_selection({"lights": [0, 5]})
    assert json.loads((selected / "selection.json").read_text()) == {"lights": [0, 5]}
    assert not (selected / "selection").exists()
    assert not [p for p in selected.iterdir() if p.name.startswith((".tmp-", ".old-"))]


# ------------------------------------------------------------------ results and exports published under a signal
def _sigterm_at(monkeypatch, prefix: str, folder: Path | None = None) -> list[str]:
    """Make the first rename to a name starting with ``prefix`` (in ``folder``, if given) send SIGTERM first;
    returns the renames' targets (of every module: atomic writes included)."""
    renames: list[str] = []
    real = os.replace

    def replace(a, b):
        b = Path(b)
        if b.name.startswith(prefix) and folder in (None, b.parent) and not any(r.startswith(prefix) for r in renames):
            os.kill(os.getpid(), signal.SIGTERM)
        renames.append(b.name if folder in (None, b.parent) else "")
        real(a, b)

    monkeypatch.setattr(os, "replace", replace)
    return renames


def test_a_sigterm_between_the_two_renames_of_results_waits_for_the_second(session_copy, cli, monkeypatch):
    """It came after ``results/`` went aside as ``.old-results-PID``: the run ended with no results folder
    (readers saw none) and the old one hidden until the next writer."""
    renames = _sigterm_at(monkeypatch, ".old-results-")
    ran = cli(["estimate", str(session_copy), "--th1", "40"])
    assert ran.code == 143, ran.err
    assert renames.count("results") == 1
    assert json.loads((session_copy / "results" / "estimation.json").read_text())["thresholds"]["th1_deg"] == 40.0
    assert not [p for p in session_copy.iterdir() if p.name.startswith((".tmp-", ".old-"))]


def test_a_sigterm_among_an_exports_renames_waits_for_the_last(session_copy, tmp_path, cli, monkeypatch):
    """An export replacing an earlier one is 15 renames: a stop after the first left one new file beside
    the other 14 of the earlier export."""
    out = tmp_path / "exp" / "e.obj"
    assert cli(["export", str(session_copy), "--format", "obj", "--out", str(out)]).code == 0
    first = {p.name: p.stat().st_ino for p in out.parent.iterdir()}
    renames = _sigterm_at(monkeypatch, "e", out.parent)
    ran = cli(["export", str(session_copy), "--format", "obj", "--out", str(out), "--replace"])
    assert ran.code == 143, ran.err
    assert sorted(r for r in renames if r) == sorted(first)
    now = {p.name: p.stat().st_ino for p in out.parent.iterdir()}
    assert sorted(now) == sorted(first) and not set(now.values()) & set(first.values())


def test_a_sigterm_between_a_texture_and_its_manifest_entry_waits_for_the_entry(tmp_path, cli, monkeypatch):
    """The scan wrote light 5's texture, then the manifest: a SIGTERM between them left the texture unlisted
    (the reader ignores it), and the resume captured it again as ``light_05-1.exr`` beside it for good."""
    from core.session import images

    real = images.write_exr

    def write_exr(path, *a, **k):
        real(path, *a, **k)
        if Path(path).name == "light_05.exr":
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(images, "write_exr", write_exr)
    out = tmp_path / "s"
    ran = cli([*SCAN, "--out", str(out), "--lights", "0,5,20"])
    assert ran.code == 143, ran.err
    listed = sorted(e["file"] for e in json.loads((out / "session.json").read_text())["textures"])
    assert listed == ["textures/light_00.exr", "textures/light_05.exr"]
    assert sorted(p.name for p in (out / "textures").iterdir()) == ["light_00.exr", "light_05.exr"]
    monkeypatch.setattr(images, "write_exr", real)
    assert cli([*SCAN, "--out", str(out), "--lights", "0,5,20", "--resume"]).code == 0
    assert sorted(p.name for p in (out / "textures").iterdir()) == ["light_00.exr", "light_05.exr", "light_20.exr"]


def _residual_files(results: Path) -> dict[str, str]:
    files = [results / "residuals.json", *sorted((results / "residuals").iterdir())]
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


def test_residuals_stopped_among_their_maps_keep_the_old_maps_and_summary(session_copy, cli, monkeypatch):
    """The maps were written one by one into residuals/, then residuals.json: a Ctrl-C at the third map left two
    new maps beside three old ones and the old summary."""
    from core.session import images

    assert cli(["residuals", str(session_copy), "--angle-samples", "2"]).code == 0
    before = _residual_files(session_copy / "results")
    real, written = images.write_exr, []

    def write_exr(path, *a, **k):
        written.append(path)
        if len(written) == 3:
            raise KeyboardInterrupt
        real(path, *a, **k)

    monkeypatch.setattr(images, "write_exr", write_exr)
    ran = cli(["residuals", str(session_copy), "--angle-samples", "3"])
    assert ran.code == 130, ran.err
    assert _residual_files(session_copy / "results") == before
    assert not [p for p in (session_copy / "results").iterdir() if p.name.startswith((".tmp-", ".old-"))]
    summary = session_copy / "results" / "residuals.json"
    inode = summary.stat().st_ino
    monkeypatch.setattr(images, "write_exr", real)
    assert cli(["residuals", str(session_copy), "--angle-samples", "3"]).code == 0
    assert sorted(_residual_files(session_copy / "results")) == sorted(before) and summary.stat().st_ino != inode


def test_residuals_refuse_a_users_file_in_their_folder(session_copy, cli):
    assert cli(["residuals", str(session_copy), "--angle-samples", "2"]).code == 0
    mine = session_copy / "results" / "residuals" / "notes.txt"
    mine.write_text("mine")
    code, _, err = cli(["residuals", str(session_copy), "--angle-samples", "2"])
    one_line_error(code, err, str(mine), "not a residual map", command="residuals")
    assert mine.read_text() == "mine"


def test_a_sigterm_between_compares_two_images_waits_for_the_second(session_copy, cli, monkeypatch):
    """``compare --replace`` wrote NAME.exr, then NAME.png: a SIGTERM between them left the new difference map
    beside the old preview."""
    assert cli(["compare", str(session_copy), "results", "ground_truth", "--out", "c"]).code == 0
    old = {s: (session_copy / f"c.{s}").stat().st_ino for s in ("exr", "png")}
    renames = _sigterm_at(monkeypatch, "c.exr", session_copy)
    ran = cli(["compare", str(session_copy), "results", "ground_truth", "--out", "c", "--replace"])
    assert ran.code == 143, ran.err
    assert "c.exr" in renames and "c.png" in renames
    assert all((session_copy / f"c.{s}").stat().st_ino != old[s] for s in ("exr", "png"))


def test_residuals_refuse_a_folder_holding_a_listed_texture(session_copy, cli):
    """A manifest may list a texture anywhere: one in ``results/residuals/`` of a light whose residual map is not
    written (here light 7, not captured but listed under light 40's entry) would go with the old folder."""
    m = json.loads((session_copy / "session.json").read_text())
    entry = next(e for e in m["textures"] if e["light"] == 40)
    (session_copy / "results" / "residuals").mkdir()
    moved = session_copy / "results" / "residuals" / "light_07.exr"
    (session_copy / entry["file"]).rename(moved)
    entry["file"] = "results/residuals/light_07.exr"
    (session_copy / "session.json").write_text(json.dumps(m))
    code, _, err = cli(["residuals", str(session_copy), "--angle-samples", "2"])
    one_line_error(code, err, str(moved), "manifest lists", command="residuals")
    assert moved.is_file()


def test_a_selection_that_cannot_stage_names_its_folder_not_the_stage(selected, cli, monkeypatch):
    """A read-only disk: the error named the hidden .tmp-selection-* folder the user never asked for."""
    import tempfile

    def read_only(*a, **k):
        raise OSError(30, "Read-only file system", str(selected / ".tmp-selection-x"))

    before = digests(selected)
    monkeypatch.setattr(tempfile, "mkdtemp", read_only)
    code, _, err = cli(["select", str(selected), "--th1", "40"])
    line = one_line_error(code, err, str(selected / "selection"), "Read-only file system", command="select")
    assert ".tmp-" not in line and digests(selected) == before
