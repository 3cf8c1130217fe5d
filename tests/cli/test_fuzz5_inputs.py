"""fuzz5: bad options and outputs found once more; each ends in one line naming the culprit, exit 2."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from reflectscan.cli import main
from tests.cli.test_bad_input import one_line_error


@pytest.fixture(scope="module")
def estimated_once(tmp_path_factory):
    """A small simulated sphere with its results (built once; tests copy it)."""
    out = tmp_path_factory.mktemp("fuzz5") / "sphere"
    assert main(["simulate", "sphere", "--out", str(out), "--size", "32x16", "--lights", "0,5,20,33,40"]) == 0
    assert main(["estimate", str(out)]) == 0
    return out


@pytest.fixture
def session_copy(estimated_once, tmp_path) -> Path:
    return Path(shutil.copytree(estimated_once, tmp_path / "sphere", symlinks=True))


# ------------------------------------------------------------------ --rig
@pytest.mark.parametrize("content, says", [
    ("{", "is not valid JSON: Expecting"),     # said "not valid JSON (is not valid JSON: ...)", without --rig
    ("{}", "no 'column_angles_deg'"),
    (None, "is a folder"),                      # a folder was looked up as FOLDER.json
    ("", "no rig given"),                       # --rig "" used the default rig silently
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
