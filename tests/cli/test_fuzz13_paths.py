"""fuzz13: arguments that start with a dash, and names with line breaks in what the commands print.

argparse takes a value that starts with ``-`` for an option unless it is a plain negative number: a light on
the -X side (``render --light -100,0,200``) was "argument --light: expected one argument", and a folder named
``-s`` was "the following arguments are required: DIR", naming neither.  A folder named across two lines was
printed ``wrote /data/a`` and a second line ``b/results`` on stdout, and ``a b`` (a folder that is not there) in
an error line.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.cli.test_bad_input import one_line_error

RENDER = ["--size", "16x16"]


@pytest.mark.parametrize("light, view, world_x", [("-100,0,200", "front", -100.0), ("-1e2,-5,2e2", "-1e1", None),
                                                  ("0,0,200", "-30", 100.0)])
@pytest.mark.parametrize("spelling", ["--light", "--lig"])
def test_an_option_value_that_starts_with_a_minus_is_its_value(session_copy, tmp_path, cli, light, view, world_x,
                                                                spelling):
    out = tmp_path / "r.png"
    ran = cli(["render", str(session_copy), spelling, light, "--view", view, *RENDER, "--out", str(out)])
    assert ran.code == 0, ran.err
    assert out.is_file()
    if world_x is not None:
        assert f"light at [{world_x}, " in ran.out


def test_an_option_still_wants_its_value(session_copy, tmp_path, cli):
    """``--light --size ...``: a name of an option is no value (argparse's own refusal)."""
    code, _, err = cli(["render", str(session_copy), "--light", "--size", "16x16", "--out", str(tmp_path / "r.png")])
    one_line_error(code, err, "--light", "expected one argument", command="render")


def test_a_value_that_starts_with_a_minus_and_a_letter_is_named_with_the_way_to_give_it(session_copy, tmp_path, cli,
                                                                                       monkeypatch):
    """``--out -r.png`` (a file whose name starts with a minus) was "argument --out: expected one argument"."""
    monkeypatch.chdir(tmp_path)
    argv = ["render", str(session_copy), "--light", "0,0,200", *RENDER]
    code, _, err = cli([*argv, "--out", "-r.png"])
    one_line_error(code, err, "argument --out: expected one argument", "given as --out=-r.png", command="render")
    ran = cli([*argv, "--out=-r.png"])
    assert ran.code == 0, ran.err
    assert (tmp_path / "-r.png").is_file()


@pytest.mark.parametrize("command", ["info", "estimate", "residuals"])
def test_a_folder_whose_name_starts_with_a_minus_is_named_with_the_ways_to_give_it(session_copy, cli, monkeypatch,
                                                                                   command):
    monkeypatch.chdir(session_copy.parent)
    session_copy.rename(session_copy.parent / "-s")
    code, _, err = cli([command, "-s"])
    one_line_error(code, err, "required: DIR", "'-s' was read as an option", "./-s, or after --", command=command)
    for given in (["./-s"], ["--", "-s"]):
        ran = cli(["info", *given])
        assert ran.code == 0, ran.err


@pytest.fixture
def two_lines(session_copy: Path) -> Path:
    """The sphere in a folder whose name holds a line break and a tab."""
    return Path(shutil.move(session_copy, session_copy.parent / "a\nb\tc"))


def test_a_name_with_a_line_break_is_printed_on_one_line(two_lines, cli):
    ran = cli(["estimate", str(two_lines), "--results", "r2"])
    assert ran.code == 0, ran.err
    wrote = [line for line in ran.out.splitlines() if line.startswith("wrote ")]
    assert wrote == [f"wrote {str(two_lines / 'r2')}".replace("\n", "\\n").replace("\t", "\\t")]


@pytest.mark.parametrize("given", ["absolute", "relative"])
def test_an_error_line_names_a_folder_with_a_line_break_as_it_is(two_lines, cli, monkeypatch, given):
    (two_lines / "textures" / "light_05.exr").write_bytes(b"x")
    monkeypatch.chdir(two_lines.parent)
    folder = str(two_lines) if given == "absolute" else two_lines.name
    code, _, err = cli(["info", folder])
    escaped = f"{folder}/textures/light_05.exr".replace("\n", "\\n").replace("\t", "\\t")
    one_line_error(code, err, escaped, "not a readable image", command="info")


# ------------------------------------------------------------------ names a session copied to Windows cannot hold
@pytest.mark.parametrize("name, says", [
    ("r ", "ends in a space or a dot"), ("r.", "ends in a space or a dot"), ("a:b", "holds ':'"),
    ("r\tq", "holds '\\t'"), ("nul", "a device name on Windows"), ("Com1.v2", "a device name on Windows"),
    ("Results", "differs from 'results' only in letter case"),
])
def test_a_results_folder_name_another_system_cannot_hold_is_refused_before_any_work(session_copy, cli, name, says):
    """The contract's folder is copied between labs: ``estimate --results 'a:b'`` made a folder that a copy to
    Windows cannot hold, and ``Results`` beside ``results`` is one folder there and on macOS."""
    before = sorted(p.relative_to(session_copy) for p in session_copy.rglob("*"))
    code, _, err = cli(["estimate", str(session_copy), "--results", name])
    one_line_error(code, err, "--results", says, "labs copy between systems", command="estimate")
    assert sorted(p.relative_to(session_copy) for p in session_copy.rglob("*")) == before


@pytest.mark.parametrize("stem", ["d/a?b", "aux", "x<y"])
def test_a_compare_stem_another_system_cannot_hold_is_refused(session_copy, cli, stem):
    code, _, err = cli(["compare", str(session_copy), "results", "ground_truth", "--out", stem])
    one_line_error(code, err, "--out", "labs copy between systems", command="compare")
    assert not list(session_copy.rglob("*.png")) or all("compare" not in p.name for p in session_copy.rglob("*.png"))


def test_a_portable_name_with_letters_of_any_script_is_taken(session_copy, cli):
    ran = cli(["estimate", str(session_copy), "--results", "résultats 2"])
    assert ran.code == 0, ran.err
    assert (session_copy / "résultats 2" / "albedo.exr").is_file()
