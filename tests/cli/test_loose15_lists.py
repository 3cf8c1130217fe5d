"""Refusals that named a list, a set or a path by its Python repr (``has channels ['Combined.R', ...]``,
``light(s) [7] selected but not captured (captured: [0, 5])``): each is written as text, one way
(:func:`core.textlist.names`)."""

from __future__ import annotations

import json

from core.session import images
from core.textlist import names
from tests.cli.test_bad_input import one_line_error

SCAN = ["scan", "--scanner", "sim", "--size", "16x8"]


def test_names_writes_items_as_text_and_cuts_a_long_list(tmp_path):
    assert names([7, 9]) == "7, 9" and names([]) == "none" and names((), empty="no light") == "no light"
    assert names([tmp_path / "a", "b"]) == f"{tmp_path / 'a'}, b"          # a path's text, not PosixPath('...')
    assert names(range(20), most=3) == "0, 1, 2, ... (20 in all)" and names(range(3), most=3) == "0, 1, 2"


def test_a_selection_of_lights_not_captured_names_them_as_text(session_copy, cli):
    captured = sorted(e["light"] for e in json.loads((session_copy / "session.json").read_text())["textures"])
    (session_copy / "selection.json").write_text(json.dumps({"lights": [captured[0], 59]}))
    ran = cli(["estimate", str(session_copy), "--results", "again"])
    line = one_line_error(ran.code, ran.err, "selection.json", command="estimate")
    assert f"light(s) 59 selected but not captured (captured: {', '.join(map(str, captured))});" in line, line
    assert "[" not in line


def test_a_texture_with_layered_channels_names_them_as_text(session_copy, cli):
    entry = json.loads((session_copy / "session.json").read_text())["textures"][0]
    tex = session_copy / entry["file"]
    data = images.read_channels(tex, ("R", "G", "B"))
    images.write_exr(tex, data, ("Combined.R", "Combined.G", "Combined.B"))
    ran = cli(["info", str(session_copy)])
    line = one_line_error(ran.code, ran.err, str(tex), command="info")
    assert "has channels Combined.R, Combined.G, Combined.B, expected R, G, B" in line, line
    assert "[" not in line and "'" not in line


def test_lights_listed_twice_or_not_candidates_are_named_as_text(tmp_path, cli):
    ran = cli([*SCAN, "--lights", "3,5,3,5", "--out", str(tmp_path / "a")])
    line = one_line_error(ran.code, ran.err, "light(s) 3, 5 are listed twice in '3,5,3,5'", command="scan")
    assert "[" not in line
    many = ",".join(str(i) for i in range(60, 72))
    ran = cli([*SCAN, "--lights", many, "--out", str(tmp_path / "b")])
    line = one_line_error(ran.code, ran.err, "light(s) 60, 61, 62, 63, 64, 65, 66, 67, ... (12 in all) are not "
                                             "candidates (0..59)", command="scan")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    assert "[" not in line
