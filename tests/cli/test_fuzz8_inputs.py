"""fuzz8: outputs that landed on the session's own files, options no later step could take, text from a manifest."""

from __future__ import annotations

import json
import os

import pytest

from tests.cli.test_bad_input import one_line_error


def _rename_range(session, name: str) -> bytes:
    """Move ``session``'s range to ``name`` (the manifest's paths are free); returns its bytes."""
    (session / "range.exr").rename(session / name)
    manifest = json.loads((session / "session.json").read_text())
    manifest["range"] = name
    (session / "session.json").write_text(json.dumps(manifest))
    return (session / name).read_bytes()


def test_export_never_writes_over_the_sessions_range_or_textures(session_copy, cli):
    """An OBJ's maps go beside it as ``NAME_albedo.exr``...: ``export --out DIR/scan.obj --replace`` wrote its
    albedo over a range the manifest names ``scan_albedo.exr`` (exit 0; ``info`` then refused the session)."""
    before = _rename_range(session_copy, "scan_albedo.exr")
    out = session_copy / "scan.obj"
    code, _, err = cli(["export", str(session_copy), "--format", "obj", "--out", str(out), "--replace"])
    one_line_error(code, err, "--out", str(out), "scan_albedo.exr", "own images", command="export")
    assert (session_copy / "scan_albedo.exr").read_bytes() == before
    assert not out.exists()


@pytest.mark.parametrize("folder", ["results", "ground_truth", "textures"])
def test_export_never_writes_into_the_sessions_own_folders(session_copy, cli, folder):
    """``export --out DIR/results/m.obj`` wrote 14 files into results/ (``render`` refuses that folder), and the
    next ``estimate`` then refused the session, as results/ held files that are not the estimation's."""
    out = session_copy / folder / "m.ply"
    before = sorted(p.name for p in (session_copy / folder).iterdir())
    code, _, err = cli(["export", str(session_copy), "--format", "ply", "--out", str(out)])
    one_line_error(code, err, "--out", str(out), f"{folder}/ holds the session's own", command="export")
    assert sorted(p.name for p in (session_copy / folder).iterdir()) == before
    inside = session_copy / "export" / "m.ply"        # a folder of the user's inside the session is fine
    assert cli(["export", str(session_copy), "--format", "ply", "--out", str(inside)]).code == 0
    assert inside.is_file()


@pytest.mark.parametrize("period", ["1e308", "1e10"])
def test_a_column_period_no_timer_takes_is_refused_before_scanning(tmp_path, cli, period):
    """``scan --column-period 1e308`` created the session, then its scanner's wait raised "OverflowError:
    timestamp out of range for platform time_t": a traceback (1e10 s: "timeout value is too large")."""
    out = tmp_path / "s"
    code, _, err = cli(["scan", "--scanner", "sim", "--size", "16x8", "--lights", "0", "--column-period", period,
                        "--out", str(out)])
    one_line_error(code, err, "--column-period", "3600", command="scan")
    assert not out.exists()


@pytest.mark.parametrize("option", ["--column-period", "--homing"])
def test_the_emulators_durations_are_bounded(cli, option):
    """The emulator took them and served; its first HOME or column then waited 1e308 s (with ``--size bad`` the
    refusal shows which option argparse checked first: now the duration)."""
    code, _, err = cli(["emulate", "scanner", option, "1e308", "--size", "bad"])
    one_line_error(code, err, option, "duration", command="emulate")


def test_a_hold_beyond_a_float_is_refused():
    """``--faults hold:1000...0@1`` (400 digits) parsed as an int, and the emulator's ``float(code)`` raised
    OverflowError in its loop when the fault came."""
    from core.errors import InvalidInput
    from hardware.faults import parse_faults
    for spec in ("hold:" + "1" * 400 + "@1", "hold:3601@1"):
        with pytest.raises(InvalidInput, match="a hold lasts 0 or more seconds, at most 3600"):
            parse_faults(spec, ("mover emulator",))
    assert parse_faults("hold:3600@1", ("mover emulator",))[0].code == 3600


@pytest.mark.parametrize("command", [["scan", "--scanner", "sim"], ["simulate", "sphere"]])
@pytest.mark.parametrize("spec", ["", "  "])
def test_empty_lights_are_refused_not_read_as_none(tmp_path, cli, command, spec):
    """``--lights "$UNSET"`` scanned (and simulated) the range alone, with exit 0: '' was read as 'none'."""
    out = tmp_path / "s"
    code, _, err = cli([*command, "--size", "16x8", "--lights", spec, "--out", str(out)])
    one_line_error(code, err, "--lights", "empty", "'none'", command=command[0])
    assert not out.exists()


def test_scan_lights_all_captures_every_candidate_of_the_rig(tmp_path, cli):
    """``scan --lights all`` was expanded to the 4096 lights any rig may have before the rig was known, then
    refused in one line of 20 kB listing lights 60 to 4095 as "not candidates"; a list of bad lights is cut."""
    out = tmp_path / "s"
    code, _, err = cli(["scan", "--scanner", "sim", "--size", "16x8", "--lights", "all", "--out", str(out)])
    assert code == 0, err
    assert len(json.loads((out / "session.json").read_text())["textures"]) == 60
    many = ",".join(str(i) for i in range(50, 200))
    code, _, err = cli(["scan", "--scanner", "sim", "--size", "16x8", "--lights", many, "--out", str(tmp_path / "t")])
    line = one_line_error(code, err, "--lights", "(140 in all)", "(0..59)", command="scan")
    assert len(line) < 300


def _edit_manifest(session, edit) -> None:
    manifest = json.loads((session / "session.json").read_text())
    edit(manifest)
    (session / "session.json").write_text(json.dumps(manifest))


def test_info_prints_a_manifests_control_characters_as_escapes(session_copy, cli):
    """Another lab's ``object`` is free-form: a name ``"duck\\nline2\\r\\x1b[2J"`` made ``info`` print an extra line
    (a script reading its lines took it for a field) and clear the terminal; a source with U+202E reversed it."""
    _edit_manifest(session_copy, lambda m: m.__setitem__(
        "object", {"name": "duck\nline2\r\x1b[2J", "source": "lab \u202ereversed"}))
    code, out, err = cli(["info", str(session_copy)])
    assert code == 0, err
    lines = out.splitlines()
    assert [ln.split()[0] for ln in lines] == ["session", "object", "size", "rig", "valid", "captured",
                                              "selection", "results", "inputs"]
    assert lines[1] == r"object    duck\nline2\r\x1b[2J (lab \u202ereversed)"


def test_an_error_naming_a_file_with_control_characters_is_one_plain_line(session_copy, cli):
    """The error line kept an ESC of a file name the manifest gave (``textures/\\x1b[2J.exr``: the terminal
    was cleared, the message gone); a newline in it was already made a space."""
    _edit_manifest(session_copy, lambda m: m["textures"][0].__setitem__("file", "textures/\x1b[2J\x07.exr"))
    code, _, err = cli(["info", str(session_copy)])
    line = one_line_error(code, err, r"textures/\x1b[2J\x07.exr", "missing", command="info")
    assert "\x1b" not in line and "\x07" not in line


def test_estimate_refuses_a_results_folder_that_is_a_link(session_copy, tmp_path, cli):
    """``results`` a link to a folder elsewhere (a bigger disk): estimate published a new results/ in the session
    and renamed the link to a hidden ``.old-results-PID`` that no writer ever removed (rmtree refuses a link),
    so the results it pointed to were out of sight.  Readers still read through the link."""
    elsewhere = tmp_path / "big-disk-results"
    (session_copy / "results").rename(elsewhere)
    (session_copy / "results").symlink_to(elsewhere)
    before = sorted(p.name for p in elsewhere.iterdir())
    code, _, err = cli(["estimate", str(session_copy)])
    one_line_error(code, err, str(session_copy / "results"), "symbolic link", "--results", command="estimate")
    assert (session_copy / "results").is_symlink() and sorted(p.name for p in elsewhere.iterdir()) == before
    assert not [p.name for p in session_copy.iterdir() if p.name.startswith(".old-")]
    assert cli(["info", str(session_copy)]).code == 0


@pytest.mark.parametrize("obj, shown", [("a lab's cup", "a lab's cup"), ({"name": {"lab": "cup"}}, "ref-sphere"),
                                        ({"name": "cup\r"}, "cup\\r")])
def test_report_takes_a_reference_whose_object_is_free_form(session_copy, tmp_path, cli, obj, shown):
    """``object`` is free-form and the reader takes a string: report's reference raised AttributeError
    (``'str' object has no attribute 'get'``), a name that is no string TypeError (unhashable), a carriage
    return a matplotlib warning of several lines on stderr."""
    _edit_manifest(session_copy, lambda m: m.__setitem__("object", obj))
    out = tmp_path / "report"
    code, _, err = cli(["report", "--objects", "", "--no-sweep", "--reference", str(session_copy), "--out", str(out)])
    assert code == 0, err
    assert "Warning" not in err
    assert list(json.loads((out / "report.json").read_text())["errors"]) == [shown]


@pytest.mark.parametrize("fmt", ["ply", "obj"])
def test_an_object_name_with_line_breaks_cannot_break_the_exported_file(session_copy, tmp_path, cli, fmt):
    """The manifest's object name went verbatim into the PLY header's ``comment`` line and the OBJ's ``o`` line:
    ``"cup\\nend_header"`` ended the PLY header early (no reader took the file, exit 0), and a newline in the
    OBJ made the rest of the name a statement of its own."""
    import trimesh
    _edit_manifest(session_copy, lambda m: m.__setitem__("object", {"name": "cup\nend_header\r\nv 1 2 3"}))
    out = tmp_path / f"m.{fmt}"
    assert cli(["export", str(session_copy), "--format", fmt, "--out", str(out)]).code == 0
    head = out.read_bytes()[:2000]
    assert head.count(b"\nend_header") == (1 if fmt == "ply" else 0) and b"\nv 1 2 3" not in head
    assert b"cup_end_header__v 1 2 3" in head
    mesh = trimesh.load(out, force="mesh", process=False)
    assert len(mesh.faces) > 0


@pytest.mark.parametrize("command", [["scan", "--scanner", "sim", "--lights", "0"], ["emulate", "scanner"]])
def test_a_fault_at_a_column_beyond_the_scan_is_refused(tmp_path, cli, command):
    """``--faults corrupt@1.16`` of a 16-column scan was never injected: the scan ended with exit 0, as if the
    recovery it was meant to test had worked (negative positions were refused already)."""
    out = tmp_path / "s"
    argv = [*command, "--size", "16x8", "--faults", "corrupt@1.16"] + (["--out", str(out)] if command[0] == "scan"
                                                                        else [])
    code, _, err = cli(argv)
    one_line_error(code, err, "corrupt@1.16", "16 columns", "never comes", command=command[0])
    assert not out.exists()


def test_residuals_never_write_through_a_link_out_of_the_results_folder(session_copy, tmp_path, cli):
    """``results/residuals`` a link to a folder of the user's: residuals wrote their ``light_NN.exr`` there, over
    the user's files of those names (a link that stays inside the results folder is followed)."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "light_00.exr").write_bytes(b"my own file")
    (session_copy / "results" / "residuals").symlink_to(mine)
    code, _, err = cli(["residuals", str(session_copy), "--angle-samples", "2"])
    one_line_error(code, err, str(session_copy / "results" / "residuals"), "symbolic link", command="residuals")
    assert sorted(p.name for p in mine.iterdir()) == ["light_00.exr"]
    assert (mine / "light_00.exr").read_bytes() == b"my own file"


def _uv_obj(folder, vt: str, textured: bool):
    """A 100 mm triangle facing the camera with texture coordinates ``vt`` (three ``u v``), and with
    ``textured`` an MTL whose ``map_Kd`` is a 4 x 4 red PNG."""
    from PIL import Image
    head = ""
    if textured:
        Image.new("RGB", (4, 4), (255, 0, 0)).save(folder / "red.png")
        (folder / "m.mtl").write_text("newmtl red\nmap_Kd red.png\n")
        head = "mtllib m.mtl\nusemtl red\n"
    path = folder / "tri.obj"
    path.write_text(head + "v -50 -50 0\nv 50 -50 0\nv 0 50 0\n" + "".join(f"vt {t}\n" for t in vt.split(","))
                    + "f 1/1 2/2 3/3\n")
    return path


def _albedo(session):
    import numpy as np
    import OpenImageIO as oiio
    a = oiio.ImageBuf(str(session / "ground_truth" / "albedo.exr")).get_pixels()
    return float(np.nanmin(a)), float(np.nanmax(a))


def test_an_obj_with_texture_coordinates_but_no_texture_gets_the_uniform_albedo(tmp_path, cli):
    """Many exporters write ``vt`` lines always: without a ``map_Kd`` trimesh's 2 x 2 placeholder image became the
    albedo, 0.127 everywhere instead of the uniform 0.7, with no word (a missing MTL was refused already)."""
    out = tmp_path / "s"
    mesh = _uv_obj(tmp_path, "0 0,1 0,0.5 1", textured=False)
    assert cli(["simulate", str(mesh), "--size", "32x16", "--lights", "0", "--out", str(out)]).code == 0
    assert _albedo(out) == pytest.approx((0.7, 0.7))


def test_a_textured_obj_with_texture_coordinates_that_are_not_numbers_is_refused(tmp_path, cli):
    """``vt nan 1`` (or inf) of a textured OBJ: sampling its texture raised IndexError, a traceback."""
    out = tmp_path / "s"
    mesh = _uv_obj(tmp_path, "0 0,nan 0,0.5 1", textured=True)
    code, _, err = cli(["simulate", str(mesh), "--size", "32x16", "--lights", "0", "--out", str(out)])
    one_line_error(code, err, str(mesh), "texture coordinates", "not finite", command="simulate")
    assert not out.exists()
    good = _uv_obj(tmp_path, "0 0,1 0,0.5 1", textured=True)     # the same, with numbers: the texture's red
    assert cli(["simulate", str(good), "--size", "32x16", "--lights", "0", "--out", str(out)]).code == 0
    assert _albedo(out)[1] == pytest.approx(1.0)


def test_the_clean_up_of_crashed_writers_never_follows_a_link_out(session_copy, tmp_path, cli):
    """Every writer first removes the ``.tmp-*`` a crashed writer left in the session, in cache/ too: with cache/
    a link to a folder of the user's (a disposable cache on a scratch disk), ``estimate`` deleted the user's
    ``.tmp-*`` files there.  (A textures/ link out of the session is refused by the reader.)"""
    folder = "cache"
    mine = tmp_path / "mine"
    (session_copy / folder).rename(mine)
    (session_copy / folder).symlink_to(mine)
    (mine / ".tmp-my-notes.txt").write_text("mine")
    (session_copy / ".tmp-left-by-a-crash").write_text("x")
    code, _, err = cli(["estimate", str(session_copy)])
    assert code == 0, err
    assert (mine / ".tmp-my-notes.txt").read_text() == "mine"
    assert not (session_copy / ".tmp-left-by-a-crash").exists()


def _results_as(session, kind: str) -> str:
    """Make ``other/`` a results folder of ``kind``; returns what the refusal must say."""
    folder = session / "other"
    if kind == "a file":
        folder.write_text("not maps")
        return "is a file, not a results folder"
    folder.mkdir()
    if kind == "a fifo":
        os.mkfifo(folder / "albedo.exr")
        return "albedo.exr is not a regular file"
    (folder / "albedo.exr").symlink_to(folder / "albedo.exr")
    return "albedo.exr is a link that leads nowhere"


@pytest.mark.parametrize("kind", ["a file", "a fifo", "a looping link"])
@pytest.mark.parametrize("command", ["render", "export", "compare"])
def test_maps_that_are_no_files_are_named_for_what_they_are(session_copy, cli, tmp_path, kind, command):
    """A results folder that is a file, or whose albedo.exr is a FIFO or a link to itself, was refused as
    having 'no albedo.exr'."""
    said = _results_as(session_copy, kind)
    out = tmp_path / "out"
    argv = {"render": ["render", str(session_copy), "--results", "other", "--light", "0,0,200", "--size", "16x16",
                       "--out", str(out.with_suffix(".png"))],
            "export": ["export", str(session_copy), "--results", "other", "--format", "ply",
                       "--out", str(out.with_suffix(".ply"))],
            "compare": ["compare", str(session_copy), "results", "other"]}[command]
    code, _, err = cli(argv)
    one_line_error(code, err, str(session_copy / "other"), said, command=command)


def test_a_manifest_link_to_nothing_is_named_so(session_copy, cli):
    """A session.json that is a link to itself was refused as 'manifest is missing'."""
    (session_copy / "session.json").unlink()
    (session_copy / "session.json").symlink_to(session_copy / "session.json")
    code, _, err = cli(["info", str(session_copy)])
    one_line_error(code, err, str(session_copy / "session.json"), "a link that leads nowhere", command="info")


def test_a_negative_light_is_refused_as_such_before_the_rig_is_known(tmp_path, cli):
    """``scan --lights -1`` named 0..4095, the syntax check's bound, not the rig's candidates."""
    code, _, err = cli(["scan", "--scanner", "sim:duck", "--mover", "sim", "--lights", "-1",
                        "--out", str(tmp_path / "s")])
    line = one_line_error(code, err, "--lights", "light(s) -1 are", "0 or more", command="scan")
    assert "4095" not in line and not (tmp_path / "s").exists()


def test_an_output_folder_that_is_a_fifo_is_named_so(tmp_path, cli):
    """``--out`` a FIFO read 'is not a regular folder, not a folder'."""
    fifo = tmp_path / "ff"
    os.mkfifo(fifo)
    code, _, err = cli(["simulate", "duck", "--size", "16x8", "--lights", "0", "--out", str(fifo)])
    one_line_error(code, err, "--out", f"{fifo} is a FIFO, socket or device, not a folder", command="simulate")
