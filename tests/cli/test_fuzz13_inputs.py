"""fuzz13: what a file records is held to what makes sense, not to the range of the options.

Round 12 gave the options physical ranges (``--th2`` 0.5 .. 89.5 deg, ``--normal-window`` 3 .. 15), and the
readers of results and selection files applied the same ranges to what the files record: ``info`` refused
another lab's ``estimation.json`` estimated with a th2 of 0.2 deg, or a ``selection.json`` whose normal window
is 17, as broken sessions.  A file is now refused only for values that mean nothing (a negative angle, one of
90 deg or more, th2 not below th1, a window that is no window); what our tools cannot redo with it, they say.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from core.errors import InvalidSession
from core.estimation import inspection_job
from core.progress import run
from core.session import RGB, Session, images
from tests.cli.test_bad_input import one_line_error


def record(session: Path, **changes: object) -> Path:
    """Rewrite ``results/estimation.json`` with ``changes`` (``th1_deg``/``th2_deg`` go into its thresholds)."""
    path = session / "results" / "estimation.json"
    d = json.loads(path.read_text())
    for key, value in changes.items():
        if key.startswith("th"):
            d["thresholds"][key] = value
        else:
            d[key] = value
    path.write_text(json.dumps(d))
    return path


@pytest.mark.parametrize("changes", [{"th2_deg": 0.2}, {"th1_deg": 0.4, "th2_deg": 0.0}, {"th1_deg": 89.9},
                                     {"normal_window": 17}, {"normal_window": 101}])
def test_info_reads_results_recorded_with_settings_beyond_the_options(session_copy, cli, changes):
    record(session_copy, **changes)
    ran = cli(["info", str(session_copy)])
    assert ran.code == 0, ran.err
    assert "inputs    results: current" in ran.out


@pytest.mark.parametrize("changes, said", [
    ({"th2_deg": -1.0}, "th2 -1: outside 0 .. 90 deg"),
    ({"th1_deg": 90}, "th1 90: outside 0 .. 90 deg"),
    ({"th1_deg": 1e300}, "th1 1e+300: outside 0 .. 90 deg"),
    ({"th1_deg": 5.0, "th2_deg": 5.0}, "th2 (5 deg) must be smaller than th1 (5 deg)"),
    ({"normal_window": 1}, "the normal window must be an odd number of pixels from 3 to 65535, got 1"),
    ({"normal_window": 16}, "got 16"),
])
def test_info_refuses_recorded_settings_that_mean_nothing(session_copy, cli, changes, said):
    path = record(session_copy, **changes)
    code, _, err = cli(["info", str(session_copy)])
    one_line_error(code, err, str(path), said)


def test_the_inspector_classifies_with_a_small_recorded_threshold(session_copy):
    """The pixel inspector redoes the classification with the recorded thresholds: 0.2 deg classifies."""
    record(session_copy, th2_deg=0.2, th1_deg=0.4)
    inspection = run(inspection_job(Session.open(session_copy)))
    assert (inspection.th1_deg, inspection.th2_deg) == (0.4, 0.2)


def test_the_inspector_says_it_cannot_fit_a_wider_recorded_window(session_copy):
    path = record(session_copy, normal_window=17)
    with pytest.raises(InvalidSession, match=r"records normal_window 17: the pixel inspector fits normals again "
                                             r"with odd windows of 3 to 15 pixels only") as e:
        run(inspection_job(Session.open(session_copy)))
    assert e.value.path == path


def test_a_selection_with_a_wider_window_reads_and_estimate_asks_for_one(session_copy, cli):
    """Another tool's selection.json with a normal window of 17: info reads it; estimate, which fits normals
    with it, names the file and the option that sets a window it fits; with the option it estimates."""
    sel = session_copy / "selection.json"
    sel.write_text(json.dumps({"lights": [0, 5, 20], "normal_window": 17}))
    assert cli(["info", str(session_copy)]).code == 0
    code, _, err = cli(["estimate", str(session_copy), "--results", "r17"])
    one_line_error(code, err, str(sel), "records normal_window 17, wider than the normal fit takes", "--normal-window")
    assert not (session_copy / "r17").exists()
    ran = cli(["estimate", str(session_copy), "--results", "r17", "--normal-window", "5"])
    assert ran.code == 0, ran.err
    assert json.loads((session_copy / "r17" / "estimation.json").read_text())["lights"] == [0, 5, 20]


@pytest.mark.parametrize("argv, option", [(["estimate", "{s}", "--th2", "0.2", "--results", "r"], "--th2"),
                                          (["select", "{s}", "--th1", "89.9"], "--th1")])
def test_the_options_keep_their_range(session_copy, cli, argv, option):
    """What our estimate and select take is still 0.5 .. 89.5 deg (estimate checked it only when it classified:
    now before the geometry is built)."""
    code, _, err = cli([a.format(s=session_copy) for a in argv])
    one_line_error(code, err, option, "outside 0.5 .. 89.5 deg")
    assert not (session_copy / "r").exists()


# ------------------------------------------------------------------ rigs in other units
def in_units(session: Path, k: float) -> Path:
    """``session`` with its textures, ``light_intensity`` and ``sensor_full_scale`` times ``k``: the same scan in
    other units (W/sr and W/m^2/sr: 1e-12; 16-bit DN with the intensity in arbitrary units: 1e4 and up)."""
    manifest = session / "session.json"
    m = json.loads(manifest.read_text())
    m["rig"]["light_intensity"] *= k
    m["rig"]["sensor_full_scale"] = m["rig"].get("sensor_full_scale", 2.0) * k
    manifest.write_text(json.dumps(m))
    for entry in m["textures"]:
        p = session / entry["file"]
        images.write_exr(p, (images.read_channels(p, RGB) * k).astype(np.float32), RGB)
    return session


@pytest.mark.parametrize("k", [1e-12, 1e-20, 1e12])
def test_a_rig_in_other_units_estimates_the_same_maps(session_copy, cli, k):
    """Round 12's ranges (light_intensity 1e-3 .. 1e15, sensor_full_scale 1e-6 .. 1e9) refused these rigs
    as broken sessions; the estimate does not depend on the units (a relative 1e-7 here)."""
    in_units(session_copy, k)
    assert cli(["info", str(session_copy)]).code == 0
    ran = cli(["estimate", str(session_copy), "--results", "units"])
    assert ran.code == 0, ran.err
    a, b = (images.read_channels(session_copy / name / "albedo.exr", RGB) for name in ("results", "units"))
    assert np.array_equal(np.isnan(a), np.isnan(b))
    assert np.nanmax(np.abs(a - b)) < 1e-5 * np.nanmax(a)


def test_render_takes_the_exposure_of_the_rigs_units(session_copy, cli, tmp_path):
    """--exposure was 1e-6 .. 1e6 whatever the units: a rig in W/m^2/sr (full scale 2e-12) needs 1e12."""
    in_units(session_copy, 1e-12)
    assert cli(["estimate", str(session_copy)]).code == 0        # the maps record the rig: estimated again
    render = ["render", str(session_copy), "--light", "0,0,200", "--size", "16x16", "--out"]
    assert cli([*render, str(tmp_path / "a.png"), "--exposure", "1e12"]).code == 0
    code, _, err = cli([*render, str(tmp_path / "b.png"), "--exposure", "1"])
    one_line_error(code, err, "--exposure 1: outside 1e+06 .. 1e+18 for this rig's sensor_full_scale 2e-12",
                   command="render")
    assert not (tmp_path / "b.png").exists()


@pytest.mark.parametrize("changes, says", [({"light_intensity": 1e-25}, "light_intensity 1e-25: outside 1e-20"),
                                           ({"sensor_full_scale": 1e35}, "sensor_full_scale 1e+35: outside")])
def test_a_rig_past_what_32_bit_floats_hold_is_still_refused(session_copy, cli, changes, says):
    manifest = session_copy / "session.json"
    m = json.loads(manifest.read_text())
    m["rig"].update(changes)
    manifest.write_text(json.dumps(m))
    code, _, err = cli(["info", str(session_copy)])
    one_line_error(code, err, str(manifest), says, command="info")


# ------------------------------------------------------------------ names from case-insensitive file systems
@pytest.mark.parametrize("rename, shown, how", [
    ("textures", "Textures", "letter case"),
    ("textures/light_05.exr", "textures/LIGHT_05.exr", "letter case"),
    ("session.json", "Session.JSON", "letter case"),
])
def test_a_name_that_differs_only_in_case_names_the_file_that_is_there(session_copy, cli, rename, shown, how):
    """A folder from a lab on Windows or macOS (their file systems do not tell case apart): the manifest's
    ``textures/light_05.exr`` is ``textures/LIGHT_05.exr`` there, and was simply "missing" here."""
    (session_copy / rename).rename(session_copy / shown)
    code, _, err = cli(["info", str(session_copy)])
    wanted = "light_00.exr" if rename == "textures" else Path(rename).name
    line = one_line_error(code, err, f"{wanted}: ", f"{session_copy / shown}", f" is there: the names differ in {how}",
                          command="info")
    assert ("rename it session.json" in line) == (rename == "session.json")


def test_a_name_in_another_unicode_form_names_the_file_that_is_there(session_copy, cli):
    """macOS writes names decomposed (NFD: i + combining diaeresis); the manifest holds them composed (NFC)."""
    import unicodedata
    manifest = session_copy / "session.json"
    m = json.loads(manifest.read_text())
    m["textures"][0]["file"] = "textures/l\u00efght_00.exr"
    manifest.write_text(json.dumps(m))
    nfd = unicodedata.normalize("NFD", "l\u00efght_00.exr")
    (session_copy / "textures" / "light_00.exr").rename(session_copy / "textures" / nfd)
    code, _, err = cli(["info", str(session_copy)])
    one_line_error(code, err, str(session_copy / "textures" / nfd), "differ in Unicode form (NFC, NFD)", command="info")


def test_two_names_that_differ_in_case_are_no_guess(session_copy, cli):
    texture = session_copy / "textures" / "light_05.exr"
    texture.rename(texture.with_name("LIGHT_05.exr"))
    (texture.with_name("Light_05.exr")).write_bytes(b"x")
    code, _, err = cli(["info", str(session_copy)])
    line = one_line_error(code, err, str(texture), "image file is missing", command="info")
    assert "is there" not in line


@pytest.mark.parametrize("command", [["residuals"], ["compare", "results", "ground_truth"]])
def test_a_results_folder_named_in_another_case_names_the_one_that_is_there(session_copy, cli, command):
    (session_copy / "results").rename(session_copy / "Results")
    code, _, err = cli([command[0], str(session_copy), *command[1:]])
    one_line_error(code, err, f"{session_copy / 'Results'} is there", "letter case", command=command[0])


def test_a_session_folder_named_in_another_case_names_the_one_that_is_there(session_copy, cli):
    asked = session_copy.with_name("SPHERE")
    code, _, err = cli(["info", str(asked)])
    one_line_error(code, err, f"{asked}: the folder does not exist ({session_copy} is there", command="info")


def test_a_threshold_the_file_does_not_record_is_said_to_be_the_default(session_copy, cli):
    """th2 25 recorded alone met our default th1 of 20: "th2 (25 deg) must be smaller than th1 (20 deg)", a th1
    the file never gave."""
    path = session_copy / "results" / "estimation.json"
    d = json.loads(path.read_text())
    d["thresholds"] = {"th2_deg": 25.0}
    path.write_text(json.dumps(d))
    code, _, err = cli(["info", str(session_copy)])
    one_line_error(code, err, str(path), "must be smaller than th1 (20 deg)", "(th1_deg not recorded: 20, the default)",
                   command="info")


def test_simulate_takes_another_sessions_manifest_as_its_rig(tmp_path, cli):
    """``simulate --rig other/session.json`` was refused ("no 'column_angles_deg'"): a manifest holds its rig
    under "rig".  Now it is that rig, resampled to ``--size``: the lights and the intensity are the manifest's."""
    src = tmp_path / "src.json"
    rig = json.loads((Path(__file__).parents[2] / "resources" / "rigs" / "cyberware3030.json").read_text())
    rig["light_intensity"] = rig["light_intensity"] * 3.0
    rig["lights_head_mm"] = rig["lights_head_mm"][:10]
    rig.pop("mover_xy_mm", None)
    src.write_text(json.dumps({"format": "reflectscan.session", "version": 1, "rig": rig}))
    out = tmp_path / "s"
    assert cli(["simulate", "sphere", "--size", "32x16", "--lights", "0,9", "--rig", str(src),
                "--out", str(out)]).code == 0
    made = json.loads((out / "session.json").read_text())["rig"]
    assert len(made["lights_head_mm"]) == 10 and made["light_intensity"] == rig["light_intensity"]
    assert cli(["simulate", "sphere", "--size", "32x16", "--lights", "10", "--rig", str(src),
                "--out", str(tmp_path / "t")]).code == 2
