"""fuzz9: a mesh's texture files, entries of a results folder that are no files, odd Unicode in names,
simulate --replace beside an estimate."""

from __future__ import annotations

import json
import os
import shutil
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from core.session import Session
from tests.cli.test_bad_input import one_line_error

# ------------------------------------------------------------------ a mesh's texture images
_TETRA_UV = ("0 -50 0 0 0\n50 50 0 1 0\n-50 50 0 0 1\n0 0 50 1 1\n"
             "3 0 1 2\n3 0 1 3\n3 1 2 3\n3 2 0 3\n")


def _uv_ply(path: Path, texture: str | None) -> Path:
    """A tetrahedron (100 mm) with texture coordinates ``s t``, naming ``texture`` as its TextureFile."""
    comment = f"comment TextureFile {texture}\n" if texture else ""
    path.write_text("ply\nformat ascii 1.0\n" + comment + "element vertex 4\n"
                    + "".join(f"property float {c}\n" for c in "xyzst")
                    + "element face 4\nproperty list uchar int vertex_indices\nend_header\n" + _TETRA_UV)
    return path


def _uv_obj(path: Path, texture: str) -> Path:
    """The same tetrahedron as an OBJ whose .mtl names ``texture`` as its map_Kd."""
    path.with_suffix(".mtl").write_text(f"newmtl m\nmap_Kd {texture}\n")
    rows = [ln.split() for ln in _TETRA_UV.splitlines()]
    path.write_text(f"mtllib {path.with_suffix('.mtl').name}\nusemtl m\n"
                    + "".join(f"v {r[0]} {r[1]} {r[2]}\nvt {r[3]} {r[4]}\n" for r in rows[:4])
                    + "".join(f"f {int(r[1]) + 1}/{int(r[1]) + 1} {int(r[2]) + 1}/{int(r[2]) + 1} "
                              f"{int(r[3]) + 1}/{int(r[3]) + 1}\n" for r in rows[4:]))
    return path


def _png_bomb(path: Path, side: int = 20000) -> None:
    """A 1-bit PNG of ``side`` x ``side`` pixels, all 0: 50 kB on disk, 400 million pixels."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    rows = zlib.compress(b"\x00" * ((side // 8 + 1) * side), 9)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", side, side, 1, 0, 0, 0, 0))
                     + chunk(b"IDAT", rows) + chunk(b"IEND", b""))


def _texture(folder: Path, kind: str) -> tuple[str, str]:
    """Put a texture image of ``kind`` in ``folder``: (its name, what the refusal must say)."""
    name = f"{kind}.png"
    if kind == "fifo":
        os.mkfifo(folder / name)
        return name, "is a FIFO, socket or device, not a file"
    if kind == "folder":
        (folder / name).mkdir()
        return name, "is a folder"
    if kind == "bomb":
        _png_bomb(folder / name)
        return name, "more than 89478485 pixels"
    return name, "cannot be read"          # missing


@pytest.mark.parametrize("kind", ["missing", "fifo", "folder", "bomb"])
@pytest.mark.parametrize("fmt", ["ply", "obj"])
def test_a_meshs_texture_image_that_cannot_be_used_is_refused_naming_it(tmp_path, cli, fmt, kind):
    """A PLY's TextureFile was read by trimesh alone, which logged any failure with its traceback and went on:
    a missing one gave its 2 x 2 placeholder as the albedo (0.127), exit 0; a FIFO blocked for ever (and
    trimesh swallowed the Ctrl-C); a 50 kB PNG of 20000 x 20000 pixels raised PIL's DecompressionBombError, a
    traceback out of an OBJ's map_Kd check.  A folder as an OBJ's texture read "Is a directory"."""
    name, says = _texture(tmp_path, kind)
    mesh = _uv_ply(tmp_path / "tetra.ply", name) if fmt == "ply" else _uv_obj(tmp_path / "tetra.obj", name)
    out = tmp_path / "s"
    code, _, err = cli(["simulate", str(mesh), "--size", "16x8", "--lights", "0", "--out", str(out)])
    one_line_error(code, err, "tetra", repr(name), says, command="simulate")
    assert not out.exists()


def test_a_ply_with_texture_coordinates_but_no_texture_gets_the_uniform_albedo(tmp_path, cli):
    """As for an OBJ (fuzz8): without a TextureFile trimesh's 2 x 2 placeholder became the albedo, 0.127."""
    out = tmp_path / "s"
    code, _, err = cli(["simulate", str(_uv_ply(tmp_path / "t.ply", None)), "--size", "16x8", "--lights", "0",
                        "--out", str(out)])
    assert code == 0, err
    s = Session.open(out)
    assert np.allclose(s.maps("ground_truth").albedo[s.valid], 0.7)


def test_a_ply_with_its_texture_is_simulated_with_it(tmp_path, cli):
    """What the check must accept: a PLY naming a PNG beside it (half white, half black)."""
    from PIL import Image
    img = np.zeros((8, 8, 3), np.uint8)
    img[:, :4] = 255
    Image.fromarray(img).save(tmp_path / "half.png")
    out = tmp_path / "s"
    code, _, err = cli(["simulate", str(_uv_ply(tmp_path / "t.ply", "half.png")), "--size", "16x8",
                        "--lights", "0", "--out", str(out)])
    assert code == 0, err
    s = Session.open(out)
    albedo = s.maps("ground_truth").albedo[s.valid]
    assert albedo.min() < 0.1 and albedo.max() > 0.9


def test_an_obj_whose_material_library_is_a_folder_says_so(tmp_path, cli):
    """``mtllib m.mtl`` naming a folder was refused as "is missing", of a path that exists."""
    (tmp_path / "m.mtl").mkdir()
    mesh = tmp_path / "t.obj"
    mesh.write_text("mtllib m.mtl\nv 0 -50 0\nv 50 50 0\nv -50 50 0\nv 0 0 50\nf 1 2 3\nf 1 2 4\nf 2 3 4\nf 3 1 4\n")
    code, _, err = cli(["simulate", str(mesh), "--size", "16x8", "--lights", "0", "--out", str(tmp_path / "s")])
    one_line_error(code, err, "t.obj", "'m.mtl' is a folder", command="simulate")


# ------------------------------------------------------------------ entries of a results folder that are no files
def _no_file(path: Path, kind: str) -> str:
    """Make ``path`` a ``kind`` of entry that is no file; returns what the refusal must say."""
    path.unlink()
    if kind == "fifo":
        os.mkfifo(path)
        return f"{path.name} is not a regular file"
    if kind == "folder":
        path.mkdir()
        return f"{path.name} is not a regular file"
    path.symlink_to(path.parent / "gone" / path.name)
    return f"{path.name} is a link that leads nowhere"


@pytest.mark.parametrize("kind", ["fifo", "folder", "dead link"])
@pytest.mark.parametrize("name", ["specular.exr", "roughness.exr"])
@pytest.mark.parametrize("command", ["info", "render", "export", "residuals"])
def test_a_specular_or_roughness_map_that_is_no_file_is_named(session_copy, tmp_path, cli, name, kind, command):
    """A results folder whose specular.exr (or roughness.exr) was a FIFO, a folder or a link to nothing was read
    as having no such map: render and export made a matte object of it, residuals predicted without the lobe
    and info passed the folder, all with exit 0 (fuzz8 named such an albedo.exr only)."""
    said = _no_file(session_copy / "results" / name, kind)
    before = sorted(p.name for p in (session_copy / "results").iterdir())
    argv = {"info": ["info", str(session_copy)],
            "render": ["render", str(session_copy), "--light", "0,0,200", "--size", "16x16",
                       "--out", str(tmp_path / "r.png")],
            "export": ["export", str(session_copy), "--format", "ply", "--out", str(tmp_path / "e.ply")],
            "residuals": ["residuals", str(session_copy), "--angle-samples", "2"]}[command]
    code, _, err = cli(argv)
    one_line_error(code, err, str(session_copy / "results"), said, command=command)
    assert sorted(p.name for p in (session_copy / "results").iterdir()) == before
    assert not any(tmp_path.glob("[re].*"))


def test_residuals_into_a_folder_holding_a_link_loop_is_one_line(session_copy, cli):
    """``results/residuals/light_05.exr`` a link to itself: residuals predicted every light, then raised
    RuntimeError('Symlink loop') out of Path.resolve, a traceback."""
    folder = session_copy / "results" / "residuals"
    folder.mkdir()
    (folder / "light_05.exr").symlink_to("light_05.exr")
    code, _, err = cli(["residuals", str(session_copy), "--angle-samples", "2"])
    one_line_error(code, err, str(folder / "light_05.exr"), "loops back on itself", command="residuals")
    assert (folder / "light_05.exr").is_symlink() and not (session_copy / "results" / "residuals.json").exists()


def test_residuals_when_the_residuals_folder_is_a_link_loop_is_one_line(session_copy, cli):
    (session_copy / "results" / "residuals").symlink_to("residuals")
    code, _, err = cli(["residuals", str(session_copy), "--angle-samples", "2"])
    one_line_error(code, err, str(session_copy / "results" / "residuals"), "loops back on itself",
                   command="residuals")


# ------------------------------------------------------------------ odd Unicode in names from another lab's folder
def _texture_named(session: Path, name: str) -> None:
    manifest = json.loads((session / "session.json").read_text())
    manifest["textures"][0]["file"] = name
    (session / "session.json").write_text(json.dumps(manifest))


@pytest.mark.parametrize("char, shown", [
    ("\u00a0", "\u00a0"),          # a no-break space (macOS copy and paste): the name as it is
    ("\u3000", "\u3000"),          # an ideographic space
    ("\u2028", "\\u2028"),         # a line separator: escaped, it ends a line
    ("\u2029", "\\u2029"),
    ("\x1c", "\\x1c"),             # a file separator (a control character str.split took for a space)
    ("\x85", "\\x85"),             # NEL
])
def test_an_error_names_a_file_with_odd_white_space_as_it_is(session_copy, cli, char, shown):
    """Error lines were joined with str.split(): a no-break space, U+2028 or \\x1c in the manifest's file name
    came out as a plain space, naming a file that is not there (and U+2028, a line break to splitlines, was
    never escaped)."""
    _texture_named(session_copy, f"textures/light{char}two.exr")
    code, _, err = cli(["info", str(session_copy)])
    line = one_line_error(code, err, f"textures/light{shown}two.exr", "missing", command="info")
    assert len(line.splitlines()) == 1


@pytest.mark.parametrize("char", ["\u2028", "\u2029"])
def test_info_prints_a_unicode_line_separator_in_the_object_name_escaped(session_copy, cli, char):
    """fuzz8 escaped control characters of the object's name; U+2028 and U+2029 (separators, not controls)
    were printed as they are and ended the line for str.splitlines, editors and some terminals."""
    manifest = json.loads((session_copy / "session.json").read_text())
    manifest["object"] = {"name": f"duck{char}line2", "source": "lab"}
    (session_copy / "session.json").write_text(json.dumps(manifest))
    code, out, err = cli(["info", str(session_copy)])
    assert code == 0, err
    line = next(ln for ln in out.splitlines() if ln.startswith("object"))
    assert line == f"object    duck\\u{ord(char):04x}line2 (lab)"


# ------------------------------------------------------------------ simulate --replace beside an estimate
@pytest.mark.parametrize("derived", ["results", "selection.json", "conventional"])
@pytest.mark.parametrize("size", ["32x16", "16x8"])
def test_simulate_replace_refuses_a_session_with_results_or_a_selection(session_copy, cli, derived, size):
    """--replace deleted the simulated session's own files only: its results/ (and selection.json) stayed beside
    the new session: of another size every reader refused the folder ("results/albedo.exr: is 32x16 pixels, the
    manifest says 16x8"), of the same size the sphere's maps went with the vase's range, rendered, exported and
    compared with exit 0.  Now refused before anything is deleted; the folder stays as it was."""
    if derived == "selection.json":
        shutil.rmtree(session_copy / "results")
        (session_copy / "selection.json").write_text(json.dumps({"lights": [5, 20]}))
    elif derived == "conventional":
        (session_copy / "results").rename(session_copy / "conventional")
    before = {p.relative_to(session_copy): p.read_bytes() for p in session_copy.rglob("*") if p.is_file()}
    code, _, err = cli(["simulate", "vase", "--size", size, "--lights", "0", "--out", str(session_copy),
                        "--replace"])
    one_line_error(code, err, str(session_copy / derived), "--replace", "remove it first", command="simulate")
    assert {p.relative_to(session_copy): p.read_bytes() for p in session_copy.rglob("*") if p.is_file()} == before


def test_simulate_replace_still_replaces_a_session_beside_a_users_files(session_copy, cli):
    """What --replace must still do: replace a simulated session with no results, keeping the user's files."""
    shutil.rmtree(session_copy / "results")
    (session_copy / "notes.txt").write_text("mine")
    code, _, err = cli(["simulate", "vase", "--size", "16x8", "--lights", "0", "--out", str(session_copy),
                        "--replace"])
    assert code == 0, err
    assert (session_copy / "notes.txt").read_text() == "mine"
    assert Session.open(session_copy).manifest["object"]["name"] == "vase"


# ------------------------------------------------------------------ a staging folder that cannot be made
@pytest.mark.parametrize("fmt", ["obj", "glb"])
def test_an_export_where_no_file_can_be_made_names_the_export_not_its_stage(session_copy, cli, fmt):
    """``export --out /proc/m.obj`` said "/proc/.tmp-export-1734@host-_6s64c3l No such file or directory": the
    hidden staging folder, a name the user never gave (as fuzz7 mended for a full disk's temporaries)."""
    code, _, err = cli(["export", str(session_copy), "--format", fmt, "--out", f"/proc/m.{fmt}"])
    line = one_line_error(code, err, f"/proc/m.{fmt}", command="export")
    assert ".tmp-" not in line


def test_a_save_as_where_no_folder_can_be_made_names_the_destination(session_copy):
    """The window's *save as* stages its copy the same way: its error named ``.tmp-saveas-*``."""
    from core.session.opening import copy_job
    with pytest.raises(OSError) as e:
        list(copy_job(session_copy, Path("/proc/copy")))
    assert e.value.filename == "/proc/copy"


# ------------------------------------------------------------------ what a reference folder holds besides the session
def test_a_reference_is_copied_without_what_is_no_file_of_it(tmp_path, cli):
    """The report copied a reference whole, links followed: a FIFO in it refused the reference ("error:
    [('.../notes.fifo', '.../notes.fifo', '`.../notes.fifo` is a named pipe')]") though the format says other
    files are ignored; a link out of it (to /, to /dev/zero) was copied with all it leads to; a link to a
    folder above copied the reference into itself until the names grew too long.  They are left out now."""
    session_copy = tmp_path / "ref"
    assert cli(["simulate", "sphere", "--out", str(session_copy), "--size", "16x8", "--lights", "2,3,44"]).code == 0
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (outside / "big.bin").write_bytes(b"not the session's")
    os.mkfifo(session_copy / "notes.fifo")
    (session_copy / "elsewhere").symlink_to(outside)
    (session_copy / "extra").mkdir()
    (session_copy / "extra" / "up").symlink_to("..")
    (session_copy / "extra" / "readme.txt").write_text("kept")
    out = tmp_path / "report"
    code, _, err = cli(["report", "--objects", "", "--no-sweep", "--reference", str(session_copy),
                        "--out", str(out), "--size", "16x8"])
    assert code == 0, err
    copy = out / "sessions" / f"ref-{session_copy.name}"
    assert sorted(p.name for p in (copy / "extra").iterdir()) == ["readme.txt"]
    assert not any(os.path.lexists(copy / n) for n in ("notes.fifo", "elsewhere"))
    assert Session.open(copy).lights == Session.open(session_copy).lights


# ------------------------------------------------------------------ an empty JSON file, one with a byte order mark
@pytest.mark.parametrize("content, says", [(b"", "is empty"), (b" \n", "is empty"),
                                           (b"\xef\xbb\xbf{}", "byte order mark (U+FEFF)")])
@pytest.mark.parametrize("name", ["session.json", "selection.json", "results/estimation.json", "rig"])
def test_an_empty_json_file_or_one_with_a_bom_says_so(session_copy, tmp_path, cli, name, content, says):
    """An empty file said "is not valid JSON: Expecting value at line 1, column 1", one that a Windows tool saved
    with a BOM "Unexpected UTF-8 BOM (decode using utf-8-sig)": Python's words, not the file's problem."""
    if name == "rig":
        path = tmp_path / "lab_rig.json"
        path.write_bytes(content)
        argv = ["simulate", "sphere", "--size", "16x8", "--lights", "0", "--rig", str(path),
                "--out", str(tmp_path / "s")]
    else:
        path = session_copy / name
        path.write_bytes(content)
        argv = ["info", str(session_copy)]
    code, _, err = cli(argv)
    one_line_error(code, err, str(path), says, command=argv[0])
    assert path.read_bytes() == content
