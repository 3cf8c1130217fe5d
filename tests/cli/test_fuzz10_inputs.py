"""fuzz10: comma lists with empty items, outputs checked before the work, absurd rig positions, OS errors'
format; each ends in one line naming the culprit, exit 2, and nothing of the user's is lost."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from tests.cli.test_bad_input import one_line_error


# ------------------------------------------------------------------ comma-separated options
@pytest.mark.parametrize("argv, option", [
    (["scan", "--scanner", "sim:sphere", "--size", "16x8", "--faults", ",,,"], "--faults"),
    (["scan", "--scanner", "sim:sphere", "--size", "16x8", "--faults", "alarm,,silence"], "--faults"),
    (["emulate", "scanner", "--faults", ","], "--faults"),
    (["report", "--objects", "sphere,,duck", "--no-sweep"], "--objects"),
    (["report", "--objects", ",,"], "--objects"),
    (["report", "--sweep-objects", "sphere,,duck"], "--sweep-objects"),
    (["simulate", "sphere", "--lights", ",3"], "--lights"),
    (["render", "S", "--light", "0,,200"], "--light"),
])
def test_an_empty_item_of_a_comma_list_is_refused_naming_the_option(tmp_path, cli, argv, option):
    """``--faults ,,,`` was read as no fault (the scan ran, exit 0), ``--objects sphere,,duck`` as two objects,
    ``--objects ,,`` said 'nothing to report on'."""
    out = tmp_path / "out"
    code, _, err = cli([*argv] + ([] if argv[0] == "emulate" else ["--out", str(out)]))
    one_line_error(code, err, option, "item", "empty", command=argv[0])
    assert not out.exists()


def test_a_comma_list_keeps_its_trailing_comma_and_an_empty_fault_plan(tmp_path, cli):
    code, out, err = cli(["scan", "--scanner", "sim:sphere", "--size", "16x8", "--lights", "3,", "--faults", "",
                          "--out", str(tmp_path / "s")])
    assert code == 0 and "1 light(s): 3" in out, err


# ------------------------------------------------------------------ outputs before the work
@pytest.fixture
def no_prediction(monkeypatch):
    """residuals' predictions fail the test: a refusal must come before them."""
    import core.relight.residuals as residuals

    def fail(*a: Any, **k: Any) -> Any:
        raise AssertionError("predicted before the output was checked")
    monkeypatch.setattr(residuals, "predict_texture", fail)


@pytest.mark.parametrize("make, named", [
    (lambda r: (r / "residuals").write_text("mine\n"), "residuals"),
    (lambda r: (r / "residuals.json").mkdir(), "residuals.json"),
    (lambda r: (r / "residuals" / "light_05.exr").mkdir(parents=True), "residuals/light_05.exr"),
])
def test_residuals_refuse_an_output_they_cannot_write_before_predicting(session_copy, cli, no_prediction, make,
                                                                       named):
    """'results/residuals' a file said "File exists" (no colon) after every light was predicted; a folder named
    residuals.json was found after the five maps were written."""
    results = session_copy / "results"
    make(results)
    code, _, err = cli(["residuals", str(session_copy)])
    line = one_line_error(code, err, str(results / named) + ":", "cannot write the residuals", command="residuals")
    assert "predicted before" not in line
    if named == "residuals":
        assert (results / "residuals").read_text() == "mine\n"
    else:
        assert not (results / "residuals" / "light_00.exr").exists()


@pytest.mark.parametrize("make, named", [
    (lambda s: (s / "selection.json").mkdir(), "selection.json"),
    (lambda s: (s / "selection").write_text("mine\n"), "selection"),
    (lambda s: (s / "selection" / "specular_curve.png").mkdir(parents=True), "specular_curve.png"),
])
def test_select_refuses_an_output_it_cannot_write_before_selecting(session_copy, cli, monkeypatch, make, named):
    """A folder named selection.json was found after the selection ran; a file named selection after
    selection.json was written (the pictures failed, half the output on disk)."""
    import reflectscan.commands.select as select
    monkeypatch.setattr(select, "select_session", lambda *a, **k: pytest.fail("selected before the check"))
    (session_copy / "selection.json").unlink(missing_ok=True)
    make(session_copy)
    code, _, err = cli(["select", str(session_copy)])
    one_line_error(code, err, named, "cannot write the selection", command="select")
    assert not (session_copy / "selection.json").is_file()


# ------------------------------------------------------------------ absurd rig positions
def _light(session: Path, light: int, position: Any) -> None:
    m = json.loads((session / "session.json").read_text())
    m["rig"]["lights_head_mm"][light] = position
    (session / "session.json").write_text(json.dumps(m))


@pytest.mark.parametrize("position, says", [
    ([1e300, 0.0, 0.0], "100 m"),
    ([0.0, 0.0, -2e5], "100 m"),
    ([0.0, 0.0, 0.0], "at or inside the object"),          # on the axis, amid the sphere
    ([0.0, 5.0, 5.0], "at or inside the object"),
])
@pytest.mark.parametrize("command", ["info", "estimate"])
def test_a_captured_light_far_away_or_inside_the_object_is_refused(session_copy, cli, position, says, command):
    """A light 1e300 mm away or on the axis inside the sphere was read, and estimate exited 0 with that light
    contributing nothing."""
    _light(session_copy, 5, position)
    code, _, err = cli([command, str(session_copy)])
    one_line_error(code, err, "session.json", "light 5", says, command=command)


def test_a_light_above_the_object_on_the_axis_is_still_read(session_copy, cli):
    """A top light over the object, on the axis, is a real set-up: not refused."""
    _light(session_copy, 5, [0.0, 400.0, 0.0])
    code, _, err = cli(["info", str(session_copy)])
    assert code == 0, err


def test_a_rig_file_with_a_light_100_m_away_is_refused_where_it_is_read(tmp_path, cli):
    rig = json.loads((Path(__file__).resolve().parents[2] / "resources/rigs/cyberware3030.json").read_text())
    rig["lights_head_mm"][3] = [1e300, 0, 0]
    path = tmp_path / "far.json"
    path.write_text(json.dumps(rig))
    out = tmp_path / "s"
    code, _, err = cli(["simulate", "sphere", "--rig", str(path), "--out", str(out), "--size", "16x8"])
    line = one_line_error(code, err, str(path), "lights_head_mm[3]", "candidate light 3", "100 m", command="simulate")
    assert line.count(str(path)) == 1, line                  # the option's path said once
    assert not out.exists()


# ------------------------------------------------------------------ OS errors: "PATH: reason"
def test_an_os_error_is_path_colon_reason(session_copy, cli):
    """``export --out /proc/x.obj`` said "/proc/x.obj No such file or directory"."""
    code, _, err = cli(["export", str(session_copy), "--format", "obj", "--out", "/proc/x.obj"])
    one_line_error(code, err, "/proc/x.obj: ", command="export")


def test_the_os_error_text_names_both_files_of_a_rename():
    from reflectscan.cli import os_error_text
    assert os_error_text(FileNotFoundError(2, "No such file or directory", "a", None, "b")) == \
        "a -> b: No such file or directory"
    assert os_error_text(OSError(28, "No space left on device")) == "No space left on device"
    assert os_error_text(OSError("plain")) == "plain"
