"""fuzz6: well-typed but impossible input found once more; each ends in one line naming the culprit, exit 2."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from core.session import images
from tests.cli.conftest import simulated_and_estimated
from tests.cli.test_bad_input import one_line_error


def _edit_manifest(session: Path, change: Any) -> None:
    m = json.loads((session / "session.json").read_text())
    change(m)
    (session / "session.json").write_text(json.dumps(m))


def _step(m: dict[str, Any]) -> float:
    return float(m["rig"]["column_angles_deg"]["step"])


# ------------------------------------------------------------------ column angles
@pytest.mark.parametrize("step", [360.0, -720.0, 1e300])
def test_a_column_step_of_whole_turns_is_refused_as_step_0(session_copy, cli, step):
    """Angles are read modulo 360, and a step of 0 was refused, but one of 360 (every column at the same
    angle too) was read: info and estimate passed, and a step of 1e300 gave a render that "did not converge"."""
    _edit_manifest(session_copy, lambda m: m["rig"]["column_angles_deg"].update(step=step))
    code, _, err = cli(["info", str(session_copy)])
    one_line_error(code, err, "session.json", "column_angles_deg.step", "modulo 360", command="info")


@pytest.mark.parametrize("factor", [8, 16])         # the sphere's 32 columns: 11.25 degrees a step -> 90, 180
def test_a_column_step_so_coarse_that_every_point_fits_is_refused(session_copy, cli, factor):
    """The range's points must lie on their columns' rays within half a column's width: with a rig step
    of 90 or 180 degrees (the range taken at 11.25) that was the whole object, and info and estimate
    passed with every view and light vector wrong.  Neighbouring columns' points must turn by the step."""
    _edit_manifest(session_copy, lambda m: m["rig"]["column_angles_deg"].update(step=factor * _step(m)))
    for command in ("info", "estimate"):
        code, _, err = cli([command, str(session_copy)])
        one_line_error(code, err, "range.exr", "turn by 11.25 degrees", "column_angles_deg", command=command)


@pytest.mark.parametrize("turns", [1, -2])
def test_a_column_step_beyond_a_turn_is_read_modulo_360(session_copy, cli, turns):
    """362.8 degrees is 2.8 (the contract reads angles modulo 360): still read, as a list of such angles."""
    _edit_manifest(session_copy, lambda m: m["rig"]["column_angles_deg"].update(step=_step(m) + 360.0 * turns))
    code, _, err = cli(["info", str(session_copy)])
    assert code == 0, err

    def listed(m: dict[str, Any]) -> None:
        start, step = m["rig"]["column_angles_deg"]["start"], _step(m)
        m["rig"]["column_angles_deg"] = [start + 720.0 * turns + step * k for k in range(m["width"])]
    _edit_manifest(session_copy, listed)
    code, _, err = cli(["info", str(session_copy)])
    assert code == 0, err


# ------------------------------------------------------------------ selection.json
@pytest.mark.parametrize("window", [2, 1, -3, "5", True, 3.0, None])
def test_info_refuses_the_selection_window_that_estimate_refuses(session_copy, cli, window):
    """estimate refused a selection.json whose normal_window is no window (not an odd integer of at least 3),
    naming it, but info (the complete check) said the folder was fine, and the window read it too.  (A wider
    window, another tool's 17, reads: tests/cli/test_fuzz13_inputs.py.)"""
    (session_copy / "selection.json").write_text(json.dumps({"lights": [0, 5], "normal_window": window}))
    for command in ("info", "estimate"):
        code, _, err = cli([command, str(session_copy)])
        one_line_error(code, err, "selection.json", "normal_window", command=command)


# ------------------------------------------------------------------ maps the interreflection cannot take
@pytest.fixture(scope="module")
def fold_once(tmp_path_factory):
    """A small matte fold (its faces see each other: the form factors are not empty), estimated once."""
    return simulated_and_estimated(tmp_path_factory, "vfold-matte")


@pytest.mark.parametrize("argv", [["render", "--light", "0,0,200", "--size", "16x16", "--out", "OUT/r.png"],
                                  ["residuals"]])
def test_an_albedo_whose_interreflection_diverges_names_its_map(fold_once, tmp_path, cli, argv):
    """The reader takes albedos up to 10 (beyond is a map in percent), but the interreflection solve needs
    rho times the form factors' row sums below 1: a fold's albedo of 3 ended render and residuals with
    "radiosity did not converge ...", naming no file."""
    s = Path(shutil.copytree(fold_once, tmp_path / "fold"))
    albedo = s / "results" / "albedo.exr"
    rgb = images.read_channels(albedo, ("R", "G", "B"))
    images.write_exr(albedo, np.where(np.isnan(rgb), np.nan, 5.0).astype(np.float32), ("R", "G", "B"))
    command, *rest = argv
    rest = [str(tmp_path) + a[3:] if a.startswith("OUT") else a for a in rest]
    code, _, err = cli([command, str(s), *rest])
    one_line_error(code, err, str(albedo), "interreflection diverge", command=command)
    code, _, err = cli([command, str(s), "--no-interreflection", *rest])
    assert code == 0, err


@pytest.mark.parametrize("spec", [",,", ",", "3,,5"])
def test_a_light_list_with_a_missing_index_is_refused(tmp_path, cli, spec):
    """``--lights ,,`` was read as no light (a range-only session written, exit 0), ``3,,5`` as two lights."""
    out = tmp_path / "s"
    code, _, err = cli(["simulate", "--out", str(out), "--size", "16x8", "--lights", spec, "sphere"])
    one_line_error(code, err, "--lights", repr(spec), command="simulate")
    assert not out.exists()


@pytest.mark.parametrize("command", ["info", "estimate"])
def test_a_texture_entry_naming_a_results_map_is_refused(session_copy, cli, command):
    """A manifest whose texture of a light is ``ground_truth/albedo.exr`` (a float RGB image of the right size
    and NaN pattern) read as a capture: info passed and estimate took the albedo for radiance."""
    def point_at_map(m):
        m["textures"][0]["file"] = "ground_truth/albedo.exr"
    _edit_manifest(session_copy, point_at_map)
    code, _, err = cli([command, str(session_copy)])
    one_line_error(code, err, "session.json", "ground_truth/albedo.exr", "parameter map", command=command)
