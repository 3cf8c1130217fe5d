"""fuzz7: commands that reported success (or left files) for output no later command accepts."""

from __future__ import annotations

import errno
from pathlib import Path

import pytest

from core.session import Session
from tests.cli.test_bad_input import _mesh_file, one_line_error


def _edge_on_triangle(folder: Path) -> Path:
    """A 100 mm triangle in the plane z = 0 through the axis: the camera sees it edge-on, a sliver of it."""
    return _mesh_file(folder / "sheet.obj", [(0, 0, 0), (100, 0, 0), (0, 100, 0)], [(1, 2, 3)])


def test_simulate_of_a_mesh_seen_edge_on_names_the_mesh_and_leaves_nothing(tmp_path, cli):
    """simulate wrote the whole session, then its closing summary read the range and refused it naming
    ``out/range.exr`` (not the mesh); every file stayed, and ``info`` refused the folder."""
    mesh, out = _edge_on_triangle(tmp_path), tmp_path / "s"
    code, _, err = cli(["simulate", str(mesh), "--size", "16x8", "--lights", "0,1", "--out", str(out)])
    one_line_error(code, err, str(mesh), "would not be a valid session", "span only", command="simulate")
    assert not out.exists()


def test_scan_with_chosen_lights_refuses_a_range_the_reader_refuses(tmp_path, cli):
    """With ``--lights 0,1`` (no selection reading the range) scan drove both texture revolutions and
    ended with exit 0 on a session that ``info`` refused; now the range is read back before a light moves."""
    mesh, out = _edge_on_triangle(tmp_path), tmp_path / "s"
    code, _, err = cli(["scan", "--scanner", f"sim:{mesh}", "--size", "16x8", "--lights", "0,1", "--out", str(out)])
    one_line_error(code, err, str(out / "range.exr"), "span only", command="scan")
    assert not (out / "textures").exists()


def test_a_simulation_stopped_by_a_full_disk_removes_the_texture_its_manifest_missed(tmp_path, cli, monkeypatch):
    """The disk filled after a texture was written and before the manifest listed it: the clean-up
    deleted what the manifest listed and left ``textures/light_01.exr`` (and so the folder) behind."""
    calls = []
    real = Session.save_manifest

    def save_manifest(self):
        calls.append(1)
        if len(calls) == 3:      # create, light 0, light 1
            raise OSError(errno.ENOSPC, "cannot write: No space left on device", str(self.root / "session.json"))
        real(self)

    monkeypatch.setattr(Session, "save_manifest", save_manifest)
    out = tmp_path / "s"
    code, _, err = cli(["simulate", "sphere", "--size", "16x8", "--lights", "0,1,2", "--out", str(out)])
    one_line_error(code, err, str(out / "session.json"), "No space left", command="simulate")
    assert not out.exists(), sorted(p.name for p in out.rglob("*"))


def test_a_failed_replacing_simulation_keeps_the_users_files(tmp_path, cli, monkeypatch):
    """The clean-up deletes only the simulator's own file names, and no texture that was there before."""
    out = tmp_path / "s"
    assert cli(["simulate", "sphere", "--size", "16x8", "--lights", "0", "--out", str(out)]).code == 0
    (out / "notes.txt").write_text("mine")
    (out / "textures" / "light_01.exr").write_bytes(b"a user's file of a simulator's name, not listed")
    monkeypatch.setattr(Session, "save_manifest", lambda self: (_ for _ in ()).throw(
        OSError(errno.ENOSPC, "cannot write: No space left on device", str(self.root / "session.json"))))
    code, _, err = cli(["simulate", "sphere", "--size", "16x8", "--lights", "1", "--out", str(out), "--replace"])
    assert code == 2, err
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "textures" / "light_01.exr").read_bytes().startswith(b"a user's file")


@pytest.mark.parametrize("kind", ["folder", "fifo"])
def test_a_mesh_path_that_is_no_file_says_what_it_is(tmp_path, cli, kind):
    """``simulate DIR.obj`` and a FIFO said "mesh file not found" of a path that exists."""
    import os
    path = tmp_path / "m.obj"
    path.mkdir() if kind == "folder" else os.mkfifo(path)
    code, _, err = cli(["simulate", str(path), "--size", "16x8", "--out", str(tmp_path / "s")])
    line = one_line_error(code, err, str(path), command="simulate")
    assert "not found" not in line and ("folder" in line if kind == "folder" else "not a regular file" in line)
    assert not (tmp_path / "s").exists()


# ------------------------------------------------------------------ names near the file system's limit
def test_an_output_of_a_legal_long_name_is_written(session_copy, tmp_path, cli):
    """A file name of 250 bytes is legal (ext4 and tmpfs take 255), but its temporary ``.tmp-NAME.XXXXXXXX.png``
    was not: render, export and compare said "File name too long" of a name the user could have written."""
    long = "a" * 246
    accented = "é" * 123                       # 246 bytes in UTF-8
    for argv in (["render", str(session_copy), "--light", "0,0,200", "--size", "32x32",
                  "--out", str(tmp_path / f"{long}.png")],
                 ["render", str(session_copy), "--light", "0,0,200", "--size", "32x32",
                  "--out", str(tmp_path / f"{accented}.exr")],
                 ["export", str(session_copy), "--format", "ply", "--out", str(tmp_path / f"{long}.ply")],
                 ["compare", str(session_copy), "results", "ground_truth", "--out", long[:250 - len(".png")]]):
        code, _, err = cli(argv)
        assert code == 0, err
    assert (tmp_path / f"{long}.png").is_file() and (tmp_path / f"{accented}.exr").is_file()
    assert not [p for p in [*tmp_path.iterdir(), *session_copy.iterdir()] if p.name.startswith(".tmp-")]


def test_an_export_whose_maps_would_get_too_long_names_is_refused_before_writing(session_copy, tmp_path, cli):
    out = tmp_path / f"{'b' * 245}.obj"        # 249 bytes, but its map NAME_albedo16.png takes 258
    code, _, err = cli(["export", str(session_copy), "--format", "obj", "--out", str(out)])
    one_line_error(code, err, "--out", "at most 255", command="export")
    assert list(tmp_path.iterdir()) == [session_copy]


def test_a_results_name_too_long_for_its_hidden_siblings_is_refused(session_copy, cli):
    """``--results`` of 250 characters: its ``.tmp-NAME-XXXXXXXX`` folder could not be made ("cannot write
    the results folder here (File name too long)"); the limit is now said in the option's terms."""
    code, _, err = cli(["estimate", str(session_copy), "--results", "c" * 201])
    one_line_error(code, err, "--results", "too long", "at most 200", command="estimate")
    code, _, err = cli(["estimate", str(session_copy), "--method", "conventional", "--results", "c" * 200])
    assert code == 0, err


# ------------------------------------------------------------------ report: --out and --reference nested
def test_a_report_inside_its_reference_is_refused_before_copying(session_copy, cli):
    """``report --reference S --out S/rep``: the reference's copy copied itself until Python's recursion
    limit (a RecursionError traceback, exit 1, 500 nested folders left in the user's session)."""
    before = sorted(p.name for p in session_copy.iterdir())
    code, _, err = cli(["report", "--objects", "", "--no-sweep", "--reference", str(session_copy),
                        "--out", str(session_copy / "rep")])
    one_line_error(code, err, "--out", "inside --reference", command="report")
    assert sorted(p.name for p in session_copy.iterdir()) == before


def test_a_reference_inside_the_reports_sessions_is_refused_and_kept(session_copy, tmp_path, cli):
    """The report deletes ``OUT/sessions/ref-NAME`` before copying the reference there: given that very
    folder as the reference, it deleted the reference."""
    out = tmp_path / "rep"
    assert cli(["report", "--objects", "", "--no-sweep", "--reference", str(session_copy), "--out", str(out)]).code == 0
    ref = out / "sessions" / f"ref-{session_copy.name}"
    assert (ref / "session.json").is_file()
    code, _, err = cli(["report", "--objects", "", "--no-sweep", "--reference", str(ref), "--out", str(out),
                        "--replace"])
    one_line_error(code, err, "--reference", "inside --out", command="report")
    assert (ref / "session.json").is_file()


# ------------------------------------------------------------------ the lock file is not a plain file
def test_a_lock_file_that_links_to_a_users_file_is_refused_and_the_file_kept(session_copy, tmp_path, cli):
    """A session folder from elsewhere held ``.reflectscan.lock -> notes.txt``: estimate opened the link, wrote
    "pid ... estimation, since ..." over the user's notes, and removed the link at the end."""
    notes = tmp_path / "notes.txt"
    notes.write_text("precious")
    (session_copy / ".reflectscan.lock").symlink_to(notes)
    for argv in (["estimate", str(session_copy)], ["select", str(session_copy)],
                 ["simulate", "sphere", "--size", "16x8", "--lights", "0", "--out", str(session_copy), "--replace"]):
        code, _, err = cli(argv)
        one_line_error(code, err, ".reflectscan.lock", "symbolic link", "remove it", command=argv[0])
        assert notes.read_text() == "precious"


@pytest.mark.parametrize("kind", ["fifo", "folder"])
def test_a_lock_file_that_is_a_fifo_or_folder_is_refused_without_blocking(session_copy, cli_process, kind):
    """A FIFO there made estimate say "Invalid argument" (naming nothing), and ``scan --resume`` wait forever
    for a writer to open it (its check of a running writer opened it for reading)."""
    import os
    lock = session_copy / ".reflectscan.lock"
    os.mkfifo(lock) if kind == "fifo" else lock.mkdir()
    for argv in (["estimate", str(session_copy)],
                 ["scan", "--scanner", "sim:sphere", "--size", "32x16", "--out", str(session_copy), "--resume"]):
        r = cli_process(*argv, timeout=60)
        one_line_error(r.code, r.err, str(lock), "remove it", command=argv[0])


# ------------------------------------------------------------------ an OBJ's material files
_TETRA = ("v 0 -50 0\nv 50 50 0\nv -50 50 0\nv 0 0 50\nvt 0 0\nvt 1 0\nvt 0 1\n"
          "f 1/1 2/2 3/3\nf 1/1 2/2 4/3\nf 2/2 3/3 4/1\nf 3/3 1/1 4/2\n")


@pytest.mark.parametrize("mtl, image, says", [
    (None, None, "material library 'tetra.mtl' is missing"),      # albedo 0.127: trimesh's 2x2 placeholder
    ("newmtl m\nmap_Kd gone.png\n", None, "'gone.png' cannot be read"),    # the uniform 0.7, silently
    ("newmtl m\nmap_Kd -s 1 1 1 junk.png\n", b"\x89PNG not really", "'junk.png' cannot be read"),
])
def test_an_obj_whose_material_files_are_missing_is_refused_naming_them(tmp_path, cli, mtl, image, says):
    """trimesh read on without the OBJ's .mtl or its texture and simulate made a session of an albedo the
    user never gave, exit 0."""
    (tmp_path / "tetra.obj").write_text("mtllib tetra.mtl\nusemtl m\n" + _TETRA)
    if mtl is not None:
        (tmp_path / "tetra.mtl").write_text(mtl)
    if image is not None:
        (tmp_path / "junk.png").write_bytes(image)
    code, _, err = cli(["simulate", str(tmp_path / "tetra.obj"), "--size", "16x8", "--lights", "0",
                        "--out", str(tmp_path / "s")])
    one_line_error(code, err, "tetra", says, command="simulate")
    assert not (tmp_path / "s").exists()


def test_our_own_textured_obj_export_simulates_with_its_texture(session_copy, tmp_path, cli):
    """What the check must accept: an OBJ with its .mtl and PNG texture beside it (our export's layout)."""
    assert cli(["export", str(session_copy), "--format", "obj", "--out", str(tmp_path / "m" / "e.obj")]).code == 0
    out = tmp_path / "s"
    code, _, err = cli(["simulate", str(tmp_path / "m" / "e.obj"), "--size", "32x16", "--lights", "0",
                        "--out", str(out)])
    assert code == 0, err
    s = Session.open(out)
    albedo = s.maps("ground_truth").albedo[s.valid]
    assert albedo.min() < 0.5 < albedo.max()        # the sphere's texture, not one uniform value


# ------------------------------------------------------------------ empty paths
@pytest.mark.parametrize("argv, option", [
    (["scan", "--scanner", "sim:sphere", "--size", "16x8", "--lights", "0", "--out", ""], "--out"),
    (["simulate", "sphere", "--size", "16x8", "--out", " "], "--out"),
    (["info", ""], "DIR"),
    (["estimate", ""], "DIR"),
    (["estimate", "x", "--results", ""], "--results"),
    (["compare", "x", "", "results"], "A"),
    (["simulate", "", "--out", "x"], "OBJECT"),
    (["simulate", "sphere", "--out", "x", "--rig", ""], "--rig"),
    (["report", "--objects", "", "--reference", "", "--out", "x"], "--reference"),
])
def test_an_empty_path_is_refused_not_read_as_the_current_folder(tmp_path, cli, monkeypatch, argv, option):
    """``scan --out "$OUT"`` with OUT unset scanned into the current folder (a session among the user's files)
    and exit 0; ``info ""`` and ``estimate ""`` then worked on the current folder."""
    monkeypatch.chdir(tmp_path)
    code, _, err = cli(argv)
    one_line_error(code, err, option, "is empty", command=argv[0])
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ a file replaced while the session is open
@pytest.mark.parametrize("command", ["estimate", "residuals", "render"])
@pytest.mark.parametrize("which", ["textures/light_05.exr", "range.exr"])   # (maps: header read just before)
def test_an_image_replaced_by_another_size_while_open_is_one_line(session_copy, tmp_path, cli, monkeypatch,
                                                                   command, which):
    """The headers are checked when the session opens, the pixels read later: a texture swapped meanwhile for
    one of another size (a re-scan copied in) gave "ValueError: operands could not be broadcast together
    with shapes (8,16) (16,32)", a traceback."""
    from core.session import images
    small = tmp_path / "small.exr"
    src = session_copy / which
    channels = ("X", "Y", "Z") if which == "range.exr" else ("R", "G", "B")
    images.write_exr(small, images.read_channels(src, channels)[::2, ::2], channels)
    real = Session.open.__func__

    def open_then_swap(cls, root):
        session = real(cls, root)
        src.write_bytes(small.read_bytes())
        return session

    monkeypatch.setattr(Session, "open", classmethod(open_then_swap))
    argv = {"estimate": ["estimate", str(session_copy), "--method", "conventional"],
            "residuals": ["residuals", str(session_copy)],
            "render": ["render", str(session_copy), "--light", "0,0,200", "--out", str(tmp_path / "r.png")]}[command]
    code, _, err = cli(argv)
    one_line_error(code, err, which, "replaced while the session was open", command=command)


def test_a_session_on_a_read_only_disk_says_so_to_a_writer(session_copy, cli, monkeypatch):
    """The lock file cannot be made on a read-only mount (a DVD, a share): the message gives the reason and
    what to do, not the advice for a bogus lock file."""
    import errno
    import os

    from core.session import lock
    real = os.open

    def read_only(path, flags, *args, **kwargs):
        if str(path).endswith(lock.LOCK_FILE):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
        return real(path, flags, *args, **kwargs)

    monkeypatch.setattr(lock.os, "open", read_only)
    code, _, err = cli(["estimate", str(session_copy)])
    line = one_line_error(code, err, ".reflectscan.lock", "Read-only file system", "writable place",
                          command="estimate")
    assert "remove it" not in line


# ------------------------------------------------------------------ names that are not UTF-8
@pytest.mark.parametrize("argv, option", [
    (["render", "S", "--light", "0,0,200", "--out", "OUT/\udcff.png"], "--out"),
    (["simulate", "sphere", "--size", "16x8", "--lights", "0", "--out", "OUT/u\udcfd"], "--out"),
    (["export", "S", "--format", "obj", "--out", "OUT/\udcfc.obj"], "--out"),
    (["info", "OUT/\udcfc"], "DIR"),
])
def test_a_path_that_is_not_utf8_is_one_line(session_copy, tmp_path, cli, argv, option):
    """Latin-1 bytes in a name (legal on Linux, and Python reads them as surrogates): OpenImageIO's binding
    took only UTF-8 text and raised "TypeError: create(): incompatible function arguments", a traceback."""
    argv = [a.replace("S", str(session_copy)) if a == "S" else a.replace("OUT", str(tmp_path)) for a in argv]
    code, _, err = cli(argv)
    one_line_error(code, err, option, "not valid UTF-8", command=argv[0])
    assert sorted(p.name for p in tmp_path.iterdir()) == [session_copy.name]


def test_the_image_functions_refuse_a_name_that_is_not_utf8(tmp_path):
    """For the window and any other caller: the reader and the writer name the file, no TypeError."""
    import numpy as np

    from core.errors import InvalidInput, InvalidSession
    from core.session import images
    name = tmp_path / "\udcfe.png"
    with pytest.raises(InvalidInput, match="not valid UTF-8"):
        images.write_png(name, np.zeros((4, 8, 3), np.uint8))
    assert list(tmp_path.iterdir()) == []
    name.write_bytes(b"\x89PNG")
    with pytest.raises(InvalidSession, match="not valid UTF-8"):
        images.read_channels(name, ("R", "G", "B"))


# ------------------------------------------------------------------ --replace over something that is no file
@pytest.mark.parametrize("command", ["render", "export-ply", "export-obj", "compare"])
def test_replace_never_puts_a_file_in_place_of_a_fifo_or_device(session_copy, tmp_path, cli, command):
    """``--replace`` renamed the new file over whatever had the name: a FIFO became a PNG, and
    ``render --out /dev/null --replace`` (as root) would replace the null device.  A FIFO stands for both."""
    import os
    target, argv = {
        "render": (tmp_path / "r.png", ["render", str(session_copy), "--light", "0,0,200", "--size", "16x16",
                                        "--out", str(tmp_path / "r.png")]),
        "export-ply": (tmp_path / "e.ply", ["export", str(session_copy), "--format", "ply",
                                            "--out", str(tmp_path / "e.ply")]),
        "export-obj": (tmp_path / "e_mask.png", ["export", str(session_copy), "--format", "obj",
                                                 "--out", str(tmp_path / "e.obj")]),
        "compare": (session_copy / "c.png", ["compare", str(session_copy), "results", "ground_truth", "--out", "c"]),
    }[command]
    os.mkfifo(target)
    code, _, err = cli([*argv, "--replace"])
    one_line_error(code, err, str(target), "not a regular file", command=argv[0])
    assert target.is_fifo()
    assert not [p for p in [*tmp_path.iterdir(), *session_copy.iterdir()] if p.name.startswith(".tmp-")]
    assert not (tmp_path / "e.obj").exists() and not (session_copy / "c.exr").exists()   # nothing half done


# ------------------------------------------------------------------ results published while an export reads them
def test_an_export_that_races_a_new_estimate_is_refused_not_mixed(session_copy, tmp_path, cli, monkeypatch):
    """Readers take no lock: an estimate that published new results between export's read of albedo.exr and of
    specular.exr gave a model of the old albedo with the new Ks, exit 0.  The results folder is renamed in as a
    whole, so its identity tells."""
    publish_after_the_albedo(monkeypatch, tmp_path)
    out = tmp_path / "e.ply"
    code, _, err = cli(["export", str(session_copy), "--format", "ply", "--out", str(out)])
    one_line_error(code, err, str(session_copy / "results"), "replaced while it was read", command="export")
    assert not out.exists()


# ------------------------------------------------------------------ JSON text that is no Unicode
@pytest.mark.parametrize("command", ["info", "estimate", "report"])
def test_a_lone_surrogate_escape_in_a_manifest_is_refused_naming_it(session_copy, tmp_path, cli, command):
    """``"name": "\\ud800 duck"`` is JSON syntax but no character: info printed it and died with
    UnicodeEncodeError, report inside matplotlib; a rewrite of the manifest could not encode it."""
    import json
    m = json.loads((session_copy / "session.json").read_text())
    m["object"] = {"name": "\ud800 duck", "source": "another lab"}
    (session_copy / "session.json").write_text(json.dumps(m))        # json writes it as the escape \ud800
    argv = {"info": ["info", str(session_copy)], "estimate": ["estimate", str(session_copy)],
            "report": ["report", "--objects", "", "--no-sweep", "--reference", str(session_copy),
                       "--out", str(tmp_path / "rep")]}[command]
    code, _, err = cli(argv)
    one_line_error(code, err, "session.json", "\\ud800", "surrogate", command=command)


def test_a_pair_of_surrogate_escapes_is_a_character_and_reads(session_copy, cli):
    import json
    m = json.loads((session_copy / "session.json").read_text())
    m["object"] = {"name": "\U0001F986 duck", "source": "another lab"}  # written as \ud83e\udd86
    (session_copy / "session.json").write_text(json.dumps(m))
    assert "\\ud83e\\udd86" in (session_copy / "session.json").read_text()
    code, out, err = cli(["info", str(session_copy)])
    assert code == 0, err
    assert "\U0001F986 duck" in out


def test_a_lone_surrogate_in_selection_json_is_refused(session_copy, cli):
    (session_copy / "selection.json").write_text('{"lights": [0, 5], "\\udc80": 1}')
    code, _, err = cli(["estimate", str(session_copy)])
    one_line_error(code, err, "selection.json", "\\udc80", command="estimate")


def test_an_interrupted_report_can_be_rerun_into_its_folder(tmp_path, cli, monkeypatch):
    """A report stopped by Ctrl-C left OUT/sessions/ and no report.json; the rerun, even with --replace,
    was refused ("holds 1 entry (sessions) and no report.json"), and the user had to delete it by hand."""
    from reflectscan.report import experiments
    real = experiments.simulated_object

    def stop_at_the_second(name, *args, **kwargs):
        if name == "vase":
            raise KeyboardInterrupt
        return real(name, *args, **kwargs)

    out = tmp_path / "rep"
    argv = ["report", "--objects", "sphere,vase", "--size", "16x8", "--no-sweep", "--out", str(out)]
    monkeypatch.setattr(experiments, "simulated_object", stop_at_the_second)
    code, _, err = cli(argv)
    assert code == 130, err
    assert not (out / "report.json").exists() and (out / "sessions" / "sphere").is_dir()
    monkeypatch.setattr(experiments, "simulated_object", real)
    code, _, err = cli(argv)
    one_line_error(code, err, "unfinished report", "--replace", command="report")
    code, _, err = cli([*argv, "--replace"])
    assert code == 0, err
    assert (out / "report.json").is_file() and sorted(p.name for p in out.iterdir()) == [
        "report.html", "report.json", "sessions"]


def publish_after_the_albedo(monkeypatch, tmp_path) -> None:
    """Make every results folder be replaced, as an estimate's publish does (a new folder renamed in), right
    after its albedo map is read."""
    import shutil

    from core.session.folder import Maps
    real = Maps._get

    def get_then_publish(self, key):
        value = real(self, key)
        if key == "albedo":
            shutil.copytree(self.folder, tmp_path / "new")
            shutil.rmtree(self.folder)
            (tmp_path / "new").rename(self.folder)
        return value

    monkeypatch.setattr(Maps, "_get", get_then_publish)
