"""fuzz16: inputs that are valid one by one and wrong together.

Two manifest entries that are one file (a symbolic link ``light_05.exr -> light_00.exr``, a hard link) were two
lights' textures from one capture: ``info``, ``select`` and ``estimate`` took them, exit 0.
"""

from __future__ import annotations

import json
import os

import pytest

from tests.cli.test_bad_input import one_line_error


@pytest.mark.parametrize("link", [os.symlink, os.link], ids=["symlink", "hardlink"])
@pytest.mark.parametrize("command", ["info", "estimate", "select"])
def test_a_texture_that_is_another_lights_file_is_refused(session_copy, cli, link, command):
    textures = session_copy / "textures"
    (textures / "light_05.exr").unlink()
    link(textures / "light_00.exr" if link is os.link else "light_00.exr", textures / "light_05.exr")
    before = sorted(p.name for p in session_copy.iterdir())
    code, _, err = cli([command, str(session_copy)])
    one_line_error(code, err, str(session_copy / "session.json"), "light 5's texture 'textures/light_05.exr'",
                   "same file as light 0's 'textures/light_00.exr'", command=command)
    assert sorted(p.name for p in session_copy.iterdir()) == before


def test_a_file_listed_twice_under_one_name_is_named_as_before(session_copy, cli):
    manifest = json.loads((session_copy / "session.json").read_text())
    manifest["textures"][1]["file"] = "textures/./" + manifest["textures"][0]["file"].split("/")[-1]
    (session_copy / "session.json").write_text(json.dumps(manifest))
    code, _, err = cli(["info", str(session_copy)])
    one_line_error(code, err, "is listed for more than one light", command="info")
