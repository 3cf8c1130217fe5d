"""fuzz16: inputs that are valid one by one and wrong together.

Two manifest entries that are one file (a symbolic link ``light_05.exr -> light_00.exr``, a hard link) were two
lights' textures from one capture: ``info``, ``select`` and ``estimate`` took them, exit 0.  A manifest another
program saved while a writer held the session was written over at the writer's next save, the edit lost.  A rig
with two candidate lights at one place (a row pasted twice) was taken by every command.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from core.session import RGB, Session, images
from tests.cli.conftest import ROOT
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


SCAN = ["scan", "--scanner", "sim:sphere", "--size", "16x8"]


def test_a_manifest_edited_during_a_scan_is_not_written_over_and_the_resume_completes(tmp_path, cli, monkeypatch):
    """An editor saves ``session.json`` (a note of the user's added) while the scan captures light 20: the scan stops
    in one line instead of writing its old copy over the edit; the resume lists every texture, the edit kept."""
    out = tmp_path / "s"
    real = images.write_exr

    def write_exr(path, *a, **k):
        if Path(path).name == "light_20.exr":
            manifest = json.loads((out / "session.json").read_text())
            manifest["notes"] = "lamp 3 flickered"
            (out / "session.json").write_text(json.dumps(manifest))
        return real(path, *a, **k)

    monkeypatch.setattr(images, "write_exr", write_exr)
    code, _, err = cli([*SCAN, "--out", str(out), "--lights", "0,5,20,33"])
    one_line_error(code, err, str(out / "session.json"), "another program changed it", "not written over",
                   command="scan")
    monkeypatch.setattr(images, "write_exr", real)
    assert json.loads((out / "session.json").read_text())["notes"] == "lamp 3 flickered"
    ran = cli([*SCAN, "--out", str(out), "--lights", "0,5,20,33", "--resume"])
    assert ran.code == 0, ran.err
    manifest = json.loads((out / "session.json").read_text())
    assert manifest["notes"] == "lamp 3 flickered"
    assert [e["file"] for e in manifest["textures"]] == [f"textures/light_{i:02d}.exr" for i in (0, 5, 20, 33)]
    assert sorted(p.name for p in (out / "textures").iterdir()) == [f"light_{i:02d}.exr" for i in (0, 5, 20, 33)]


def test_a_manifest_rewritten_in_another_layout_is_no_change(tmp_path, cli, monkeypatch):
    """The same content indented otherwise, keys in another order (a formatter run on it): the scan goes on."""
    out = tmp_path / "s"
    real = images.write_exr

    def write_exr(path, *a, **k):
        if Path(path).name == "light_05.exr":
            manifest = json.loads((out / "session.json").read_text())
            (out / "session.json").write_text(json.dumps(dict(reversed(manifest.items())), indent=7))
        return real(path, *a, **k)

    monkeypatch.setattr(images, "write_exr", write_exr)
    ran = cli([*SCAN, "--out", str(out), "--lights", "0,5,20"])
    assert ran.code == 0, ran.err
    assert len(json.loads((out / "session.json").read_text())["textures"]) == 3


@pytest.mark.parametrize("command", ["info", "select", "estimate"])
def test_two_candidate_lights_at_one_place_are_refused_naming_both(session_copy, cli, command):
    manifest = json.loads((session_copy / "session.json").read_text())
    lights = manifest["rig"]["lights_head_mm"]
    lights[7] = [x + 1e-4 for x in lights[2]]           # a row pasted twice (to a tenth of a micrometre)
    (session_copy / "session.json").write_text(json.dumps(manifest))
    code, _, err = cli([command, str(session_copy)])
    one_line_error(code, err, str(session_copy / "session.json"), "lights_head_mm[7] (candidate light 7)",
                   "place of lights_head_mm[2]", command=command)


def test_a_rig_file_with_a_candidate_given_twice_is_refused_before_simulating(tmp_path, cli):
    rig = json.loads((ROOT / "resources/rigs/cyberware3030.json").read_text())
    rig["lights_head_mm"][59] = rig["lights_head_mm"][0]
    (tmp_path / "rig.json").write_text(json.dumps(rig))
    code, _, err = cli(["simulate", "sphere", "--rig", str(tmp_path / "rig.json"), "--out", str(tmp_path / "s"),
                        "--size", "16x8"])
    one_line_error(code, err, "--rig", "lights_head_mm[59]", "place of lights_head_mm[0]", command="simulate")
    assert not (tmp_path / "s").exists()


def test_candidates_a_millimetre_apart_are_two_places(session_copy, cli):
    manifest = json.loads((session_copy / "session.json").read_text())
    lights = manifest["rig"]["lights_head_mm"]
    lights[7] = [lights[2][0] + 1.0, lights[2][1], lights[2][2]]
    (session_copy / "session.json").write_text(json.dumps(manifest))
    assert cli(["info", str(session_copy)]).code == 0


def test_two_candidates_the_mover_puts_at_one_place_are_refused(session_copy, cli):
    manifest = json.loads((session_copy / "session.json").read_text())
    manifest["rig"]["mover_xy_mm"][9] = list(manifest["rig"]["mover_xy_mm"][4])
    (session_copy / "session.json").write_text(json.dumps(manifest))
    code, _, err = cli(["info", str(session_copy)])
    one_line_error(code, err, "mover_xy_mm[9] (candidate light 9)", "place of mover_xy_mm[4]", command="info")


def test_a_texture_copied_for_another_light_is_refused_by_estimate(session_copy, cli):
    """A copy (``cp light_00.exr light_05.exr``: another file, the same bytes) is no capture of light 5."""
    textures = session_copy / "textures"
    (textures / "light_05.exr").write_bytes((textures / "light_00.exr").read_bytes())
    before = (session_copy / "results" / "albedo.exr").read_bytes()
    code, _, err = cli(["estimate", str(session_copy)])
    one_line_error(code, err, str(textures / "light_05.exr"), str(textures / "light_00.exr"), "light 0's texture",
                   "not a capture of light 5", command="estimate")
    assert (session_copy / "results" / "albedo.exr").read_bytes() == before


def test_two_uniform_textures_alike_are_not_taken_for_a_copy(session_copy, cli):
    """Two lights that gave one value everywhere (all dark here) have the same bytes without a copy: the
    estimate goes on and the remaining lights give the albedo."""
    s = Session.open(session_copy)
    for light in (0, 5):
        s.add_texture(light, np.where(np.isnan(s.texture(light)), np.nan, 0.0).astype(np.float32))
    assert (session_copy / "textures" / "light_00.exr").read_bytes() == \
        (session_copy / "textures" / "light_05.exr").read_bytes()
    ran = cli(["estimate", str(session_copy), "--results", "dark"])
    assert ran.code == 0, ran.err
    assert np.isfinite(images.read_channels(session_copy / "dark" / "albedo.exr", RGB)).any()
