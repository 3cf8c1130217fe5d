"""fuzz12: sessions too large for the memory, numbers finite but past meaning, simulated textures no reader takes.

``estimate`` and ``select`` had no memory check (render's ``--size`` had one): a session the memory cannot hold
ran until the kernel's out-of-memory killer ended it without a word.  ``--th2 1e-300`` estimated no lobe
anywhere, ``compare --scale 1e-300`` drew every difference white, ``render --exposure 1e300`` a white picture,
a rig's ``column_angles_deg.step`` of 1e-300 put every column at one angle and its ``light_intensity`` of 1e14
made ``simulate`` write textures that ``info`` then refused; each was exit 0.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from core import limits
from core.errors import InvalidRig
from core.session import Rig
from reflectscan import options
from tests.cli.test_bad_input import one_line_error

RIG = Path(__file__).resolve().parents[2] / "resources" / "rigs" / "cyberware3030.json"


# ------------------------------------------------------------------ memory
@pytest.mark.parametrize("argv", [["estimate"], ["select"], ["residuals"],
                                  ["render", "--light", "0,0,200", "--size", "16x16", "--out", "{o}/r.png"],
                                  ["export", "--format", "ply", "--out", "{o}/e.ply"]])
def test_a_session_the_memory_cannot_hold_is_refused_before_the_work(session_copy, tmp_path, cli, monkeypatch,
                                                                     argv):
    """The 32 x 16 sphere, at a megabyte a pixel, needs about 0.8 GB, and 0.4 GB are available; with 2 GB it
    runs.  residuals, render and export grow with the session too (1.1, 0.5 and 0.5 GB for the 512 x 256 duck
    with 12 lights); render's own image is counted by its --size."""
    command, *rest = argv
    run = [command, str(session_copy), *(a.format(o=tmp_path) for a in rest)]
    before = {p: p.stat().st_mtime_ns for p in session_copy.rglob("*")}
    monkeypatch.setattr(options, "available_memory", lambda: 400_000_000)
    monkeypatch.setitem(options.PER_PIXEL_BYTES, command, (1_000_000, 0))
    code, _, err = cli(run)
    line = one_line_error(code, err, str(session_copy), "32x16", "needs about 0.8 GB of memory and 0.4 GB are "
                          "available", command=command)
    assert ("60 candidate lights" if command == "select" else "5 captured textures") in line
    assert {p: p.stat().st_mtime_ns for p in session_copy.rglob("*")} == before
    assert sorted(tmp_path.iterdir()) == [session_copy]
    monkeypatch.setattr(options, "available_memory", lambda: 2_000_000_000)
    assert cli(run).code == 0


def test_the_memory_model_covers_what_was_measured_and_lets_the_duck_run_on_a_small_machine():
    """Peaks measured on the duck (GB): estimate 0.90 at 512 x 256 with 12 textures, 2.84 at 1024 x 512 with 12,
    0.76 at 256 x 128 with 60; select 0.50 at 512 x 256 and 1.44 at 1024 x 512 with 60 candidates; residuals
    0.53 and 1.08, export 0.23 and 0.53 at 256 x 128 and 512 x 256 with 12.  The model is above each, by at most
    half (export: what it takes before its first image weighs most), and the 512 x 256 duck with 12 lights fits
    in 1.5 GB."""
    for command, w, h, n, peak in [("estimate", 512, 256, 12, 0.90e9), ("estimate", 1024, 512, 12, 2.84e9),
                                   ("estimate", 256, 128, 60, 0.76e9), ("select", 512, 256, 60, 0.50e9),
                                   ("select", 1024, 512, 60, 1.44e9), ("residuals", 256, 128, 12, 0.53e9),
                                   ("residuals", 512, 256, 12, 1.08e9), ("export", 512, 256, 12, 0.53e9)]:
        assert peak < options.session_bytes(command, w, h, n) < 1.5 * peak, (command, w, h, n)
    assert options.session_bytes("estimate", 512, 256, 12) < 1.5e9
    assert options.session_bytes("select", 512, 256, 60) < 1.5e9


# ------------------------------------------------------------------ numbers past meaning
@pytest.mark.parametrize("argv, named", [
    (["select", "{s}", "--th2", "1e-300", "--th1", "1e-299"], "--th1"),
    (["select", "{s}", "--th1", "89.9"], "--th1"),
    (["select", "{s}", "--tr", "1e-300"], "--tr"),
    (["select", "{s}", "--tr-diffuse", "0.001"], "--tr-diffuse"),
    (["estimate", "{s}", "--th2", "1e-300"], "--th2"),
    (["estimate", "{s}", "--th2", "0.4", "--fit-below", "12"], "--th2"),
    (["render", "{s}", "--light", "0,0,200", "--size", "16x16", "--exposure", "1e300", "--out", "{o}/r.png"],
     "--exposure"),
    (["render", "{s}", "--light", "0,0,200", "--size", "16x16", "--exposure", "1e-300", "--out", "{o}/r.png"],
     "--exposure"),
    (["compare", "{s}", "results", "ground_truth", "--scale", "1e-300"], "--scale"),
    (["compare", "{s}", "results", "ground_truth", "--scale", "1e300"], "--scale"),
    (["emulate", "mover", "--rate", "1e-300"], "--rate"),
])
def test_a_number_past_its_physical_range_is_refused_naming_the_option(session_copy, tmp_path, cli, argv, named):
    before = sorted(p.relative_to(session_copy) for p in session_copy.rglob("*"))
    code, _, err = cli([a.format(s=session_copy, o=tmp_path) for a in argv])
    line = one_line_error(code, err, named, "outside")
    assert sorted(p.relative_to(session_copy) for p in session_copy.rglob("*")) == before
    assert not (tmp_path / "r.png").exists()
    r = limits.RANGES[{"--th1": "th1_deg", "--th2": "th2_deg", "--tr": "tr", "--tr-diffuse": "tr_diffuse",
                       "--exposure": "exposure", "--scale": "scale", "--rate": "rate_mm_s"}[named]]
    assert f"{r.lo:g} .. {r.hi:g}" in line


def test_numbers_at_the_ends_of_their_ranges_still_run(session_copy, tmp_path, cli):
    for argv in (["select", str(session_copy), "--th1", "89.5", "--th2", "0.5", "--tr", "0.01"],
                 ["render", str(session_copy), "--light", "0,0,200", "--size", "16x16", "--exposure", "1e6",
                  "--out", str(tmp_path / "r.png")],
                 ["compare", str(session_copy), "results", "ground_truth", "--scale", "1e-9"]):
        ran = cli(argv)
        assert ran.code == 0, ran.err


def _rig(**changes) -> dict:
    d = json.loads(RIG.read_text())
    d.update(changes)
    return d


@pytest.mark.parametrize("changes, says", [
    ({"column_angles_deg": {"start": 0, "step": 1e-300}}, "column_angles_deg.step 1e-300: by 1e-300: outside"),
    ({"column_angles_deg": {"start": 0, "step": 359.99999}}, "column_angles_deg.step 359.99999: by"),
    ({"light_intensity": 1e-30}, "light_intensity 1e-30: outside 1e-20 .. 1e+30"),
    ({"light_intensity": 1e300}, "light_intensity 1e+300: outside"),
    ({"sensor_full_scale": 1e-300}, "sensor_full_scale 1e-300: outside"),
    ({"sensor_full_scale": 0}, "sensor_full_scale 0: outside"),
    ({"range_rows_mm": {"top": 1e300, "bottom": 0}}, "range_rows_mm.top 1e+300: outside -100000 .. 100000 mm"),
    ({"mover_xy_mm": [[0, 0]] * 59 + [[0, -1e300]]}, "mover_xy_mm of light 59 reaches 1e+300: outside"),
])
def test_a_rig_number_past_its_physical_range_is_refused_naming_it(changes, says):
    with pytest.raises(InvalidRig, match="^rig: ") as e:
        Rig.from_dict(_rig(**changes), 64)
    assert says in str(e.value) and "\n" not in str(e.value)


def test_a_rig_number_past_its_range_in_a_session_names_its_manifest(session_copy, cli):
    manifest = session_copy / "session.json"
    m = json.loads(manifest.read_text())
    m["rig"]["column_angles_deg"] = {"start": 0, "step": 1e-300}
    manifest.write_text(json.dumps(m))
    code, _, err = cli(["info", str(session_copy)])
    one_line_error(code, err, str(manifest), "column_angles_deg.step", "outside", command="info")


def test_a_simulation_whose_rig_makes_textures_no_reader_takes_is_refused_and_leaves_nothing(tmp_path, cli):
    """light_intensity 1e14 is within its range, but with the default full scale of 2 the sphere's textures
    hold radiance of 9e7: simulate wrote them (exit 0) and info refused the session."""
    rig = tmp_path / "bright.json"
    rig.write_text(json.dumps(_rig(light_intensity=1e14)))
    out = tmp_path / "s"
    code, _, err = cli(["simulate", "sphere", "--size", "32x16", "--lights", "0,5", "--rig", str(rig),
                        "--out", str(out)])
    one_line_error(code, err, f"--rig {str(rig)!r}", "light_intensity 1e+14", "light_00.exr", command="simulate")
    assert not out.exists()
    rig.write_text(json.dumps(_rig(light_intensity=1e6)))
    assert cli(["simulate", "sphere", "--size", "32x16", "--lights", "0,5", "--rig", str(rig),
                "--out", str(out)]).code == 0
    assert cli(["info", str(out)]).code == 0


@pytest.mark.parametrize("selection, key", [({"lights": [0, 0, 5]}, "lights"),
                                            ({"lights": [0, 5], "excluded": [20, 20]}, "excluded")])
@pytest.mark.parametrize("command", ["info", "estimate"])
def test_a_selection_listing_a_light_twice_is_refused_naming_it(session_copy, cli, selection, key, command):
    """``estimate`` merged ``[0, 0, 5]`` into lights 0 and 5 (exit 0): the manifest refuses a light listed twice,
    and so does ``--lights`` (fuzz11); the selection file is a contract file as well."""
    path = session_copy / "selection.json"
    path.write_text(json.dumps(selection))
    code, _, err = cli([command, str(session_copy)])
    one_line_error(code, err, str(path), f"'{key}' lists light", "more than once", command=command)
