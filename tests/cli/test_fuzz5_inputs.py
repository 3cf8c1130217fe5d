"""fuzz5: bad options and outputs found once more; each ends in one line naming the culprit, exit 2."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tests.cli.test_bad_input import one_line_error


# ------------------------------------------------------------------ --rig
@pytest.mark.parametrize("content, says", [
    ("{", "is not valid JSON: Expecting"),     # said "not valid JSON (is not valid JSON: ...)", without --rig
    ("{}", "no 'column_angles_deg'"),
    (None, "is a folder"),                      # a folder was looked up as FOLDER.json
    ("", "is empty"),                           # --rig "" used the default rig silently (fuzz7: every empty path)
])
def test_a_bad_rig_file_is_one_line_naming_the_option(tmp_path, cli, content, says):
    if content is None:
        rig = tmp_path / "rigs"
        rig.mkdir()
    elif content == "":
        rig = Path("")
    else:
        rig = tmp_path / "rig.json"
        rig.write_text(content)
    arg = "" if content == "" else str(rig)
    out = tmp_path / "s"
    code, _, err = cli(["simulate", "sphere", "--size", "16x8", "--rig", arg, "--out", str(out)])
    line = one_line_error(code, err, "--rig", says, command="simulate")
    assert line.count("valid JSON") <= 1, line
    assert not out.exists()


# ------------------------------------------------------------------ outputs
RENDER = ["--light", "0,0,200", "--size", "16x16"]


@pytest.mark.parametrize("name", ["r.png", "notes.png", "r.exr"])
def test_render_never_writes_over_an_existing_file_without_replace(session_copy, tmp_path, cli, name):
    """render --out wrote over any existing file (a user's notes named .png too); export refused without
    --replace.  Now render does as export."""
    out = tmp_path / name
    out.write_text("the user's own file")
    code, _, err = cli(["render", str(session_copy), *RENDER, "--out", str(out)])
    one_line_error(code, err, "--out", str(out), "already exists", "--replace", command="render")
    assert out.read_text() == "the user's own file"
    code, _, err = cli(["render", str(session_copy), *RENDER, "--out", str(out), "--replace"])
    assert code == 0, err
    assert out.read_bytes() != b"the user's own file"


def _below_a_file(tmp_path: Path, name: str) -> Path:
    (tmp_path / "afile").write_text("not a folder")
    return tmp_path / "afile" / name


@pytest.mark.parametrize("argv, name, command", [
    (["render", "SESSION", *RENDER, "--out"], "x.png", "render"),        # said "File exists: 'afile'"
    (["export", "SESSION", "--format", "obj", "--out"], "x.obj", "export"),
    (["export", "SESSION", "--format", "glb", "--out"], "sub/x.glb", "export"),   # said "Not a directory"
    (["simulate", "sphere", "--size", "16x8", "--out"], "s", "simulate"),
    (["scan", "--scanner", "sim:sphere", "--mover", "sim", "--size", "16x8", "--out"], "s", "scan"),
    (["report", "--objects", "sphere", "--out"], "r", "report"),
    (["gui", "--session", "SESSION", "--screenshot"], "x.png", "gui"),          # said "afile: the output folder
])                                                                              # does not exist"
def test_an_output_below_a_file_says_it_is_not_a_folder(session_copy, tmp_path, cli, monkeypatch, argv, name,
                                                         command):
    monkeypatch.setenv("QT_QPA_PLATFORM", "offscreen")
    out = _below_a_file(tmp_path, name)
    argv = [str(session_copy) if a == "SESSION" else a for a in argv] + [str(out)]
    code, _, err = cli(argv)
    line = one_line_error(code, err, str(out), "afile is a file, not a folder", command=command)
    assert ("--screenshot" if command == "gui" else "--out") in line, line
    assert (tmp_path / "afile").read_text() == "not a folder"


def test_compare_below_a_file_of_the_session_says_it_is_not_a_folder(session_copy, cli):
    """compare --out notes/x, where notes is a file in the session, said "s/notes File exists"."""
    (session_copy / "notes").write_text("the user's notes")
    code, _, err = cli(["compare", str(session_copy), "results", "ground_truth", "--out", "notes/x"])
    one_line_error(code, err, "--out", "notes is a file, not a folder", command="compare")
    assert (session_copy / "notes").read_text() == "the user's notes"


def test_render_into_a_missing_folder_names_it(session_copy, tmp_path, cli):
    out = tmp_path / "nodir" / "x.png"
    code, _, err = cli(["render", str(session_copy), *RENDER, "--out", str(out)])
    one_line_error(code, err, "--out", "nodir does not exist", command="render")


# ------------------------------------------------------------------ report --reference
def test_two_references_of_one_name_get_a_copy_each(estimated_once, tmp_path, cli):
    """Two --reference folders named alike: the second copy replaced the first inside the report folder (and
    its numbers the first's).  Each gets its own copy now; the same folder twice is refused."""
    a, b = tmp_path / "a" / "sphere", tmp_path / "b" / "sphere"
    for d in (a, b):
        shutil.copytree(estimated_once, d, symlinks=True)
    out = tmp_path / "report"
    code, _, err = cli(["report", "--objects", "", "--reference", str(a), "--reference", str(b), "--out", str(out),
                        "--no-sweep"])
    assert code == 0, err
    assert sorted(p.name for p in (out / "sessions").iterdir()) == ["ref-sphere", "ref-sphere-2"]
    assert len(json.loads((out / "report.json").read_text())["errors"]) == 2
    code, _, err = cli(["report", "--objects", "", "--reference", str(a), "--reference", str(a) + "/",
                        "--out", str(tmp_path / "r2"), "--no-sweep"])
    one_line_error(code, err, "--reference", "same folder", command="report")
    assert not (tmp_path / "r2").exists()


# ------------------------------------------------------------------ results/estimation.json values
@pytest.mark.parametrize("text, says", [
    ('{"thresholds": {"th1_deg": 10, "th2_deg": 40}}', "th2"),        # info said nothing, the inspector refused
    ('{"thresholds": {"th1_deg": 95, "th2_deg": 8}}', "th1"),
    ('{"thresholds": {"th2_deg": -1}}', "th2"),
    ('{"normal_window": 2}', "normal window"),
    ('{"normal_window": 16}', "normal window"),     # 17 reads (another tool's wider window): test_fuzz13_inputs.py
])
def test_info_refuses_the_summary_values_the_inspector_refuses(session_copy, cli, text, says):
    summary = session_copy / "results" / "estimation.json"
    summary.write_text(text)
    code, _, err = cli(["info", str(session_copy)])
    one_line_error(code, err, str(summary), says, command="info")
