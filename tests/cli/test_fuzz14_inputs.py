"""fuzz14: inputs that change while they are read, mtimes that lie, and inputs given twice.

``estimate`` digests the range and the textures first and reads them later: another program rewriting a texture
meanwhile gave maps of its new pixels under the digests of the old ones ("current").  The digests' cache kept a
file by its size and mtime: rewritten in place with both kept (``cp -p``, a clock set back), it stayed "current"
for good in a long-lived window.  ``compare A A`` wrote a difference map of zeros, exit 0.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from core.session import RGB, Session, check_inputs, images
from tests.cli.test_bad_input import one_line_error


def test_a_texture_rewritten_while_estimate_reads_it_is_named_and_nothing_is_written(session_copy, cli,
                                                                                       monkeypatch):
    results = session_copy / "results"
    before = (results / "albedo.exr").read_bytes()
    texture = session_copy / "textures" / "light_05.exr"
    real = images.read_channels

    def read_channels(path, *a, **k):       # another program writes the texture between the digest and the read
        if Path(path) == texture:
            img = real(path, *a, **k)
            images.write_exr(texture, img * 0.5, RGB)
        return real(path, *a, **k)

    monkeypatch.setattr(images, "read_channels", read_channels)
    code, _, err = cli(["estimate", str(session_copy)])
    one_line_error(code, err, str(texture), "changed while the estimation read it", "run it again",
                   command="estimate")
    assert (results / "albedo.exr").read_bytes() == before
    assert not [p for p in session_copy.iterdir() if p.name.startswith((".tmp-", ".old-"))]


def test_a_texture_rewritten_in_place_with_its_size_and_mtime_kept_is_seen_stale(session_copy):
    """The window checks its results again after a capture; the in-process digest cache must not hide it."""
    session = Session.open(session_copy)
    assert check_inputs(session).state == "current"
    texture = session_copy / "textures" / "light_05.exr"
    st = texture.stat()
    with open(texture, "r+b") as f:        # in place (the same inode and size); a lying tool puts the mtime back
        f.seek(-1, os.SEEK_END)
        last = f.read(1)
        f.seek(-1, os.SEEK_END)
        f.write(bytes([last[0] ^ 0xFF]))
    os.utime(texture, ns=(st.st_atime_ns, st.st_mtime_ns))
    now = texture.stat()
    assert (now.st_ino, now.st_size, now.st_mtime_ns) == (st.st_ino, st.st_size, st.st_mtime_ns)
    check = check_inputs(Session.open(session_copy))
    assert check.state == "stale" and check.recaptured == (5,)


def test_compare_of_a_results_folder_with_itself_is_refused(session_copy, cli):
    code, _, err = cli(["compare", str(session_copy), "results", "results"])
    one_line_error(code, err, "results", "same", command="compare")
    assert not list(session_copy.glob("compare_*"))


def test_compare_of_a_results_folder_with_a_link_to_it_is_refused(session_copy, cli):
    (session_copy / "mine").symlink_to("results")
    code, _, err = cli(["compare", str(session_copy), "mine", "results"])
    one_line_error(code, err, "mine", "results", "same", command="compare")
    assert not list(session_copy.glob("compare_*"))



@pytest.mark.parametrize("spec", ["sim:", "sim: ", " sim:"])
def test_a_simulated_scanner_with_an_empty_object_is_refused_not_the_duck(tmp_path, cli, spec):
    """``--scanner sim:$OBJECT`` with ``OBJECT`` unset scanned the duck, exit 0 (``sim`` alone still does)."""
    out = tmp_path / "s"
    code, _, err = cli(["scan", "--scanner", spec, "--size", "16x8", "--lights", "0", "--out", str(out)])
    one_line_error(code, err, "--scanner", "nothing after 'sim:'", command="scan")
    assert not out.exists()


def _red_triangle(folder: Path, end: bytes, obj_head: bytes = b"", mtl_head: bytes = b"") -> Path:
    """A 100 mm triangle textured by a 4 x 4 red PNG through its MTL, lines ending in ``end``."""
    from PIL import Image
    Image.new("RGB", (4, 4), (255, 0, 0)).save(folder / "red.png")
    (folder / "m.mtl").write_bytes(mtl_head + end.join([b"newmtl red", b"map_Kd red.png", b""]))
    obj = folder / "tri.obj"
    obj.write_bytes(obj_head + end.join([b"mtllib m.mtl", b"usemtl red", b"v -50 -50 0", b"v 50 -50 0", b"v 0 50 0",
                                         b"vt 0 0", b"vt 1 0", b"vt 0.5 1", b"f 1/1 2/2 3/3", b""]))
    return obj


@pytest.mark.parametrize("end", [b"\r\n", b"\n"])
def test_a_mesh_with_windows_line_ends_keeps_its_texture(tmp_path, cli, end):
    """Another lab's OBJ and MTL with CR LF line ends: ``map_Kd red.png`` + CR matched none of our checks, and
    the red texture was left out: the uniform 0.7, exit 0."""
    import OpenImageIO as oiio
    out = tmp_path / "s"
    mesh = _red_triangle(tmp_path, end)
    assert cli(["simulate", str(mesh), "--size", "32x16", "--lights", "0", "--out", str(out)]).code == 0
    albedo = oiio.ImageBuf(str(out / "ground_truth" / "albedo.exr")).get_pixels()
    assert np.nanmax(albedo[..., 0]) == pytest.approx(1.0) and np.nanmax(albedo[..., 1]) == 0


@pytest.mark.parametrize("where", ["tri.obj", "m.mtl"])
def test_a_mesh_file_with_a_byte_order_mark_is_refused_naming_it(tmp_path, cli, where):
    """A BOM made the mesh reader lose the first line: the OBJ's ``mtllib`` (uniform albedo) or the MTL's
    ``newmtl`` (the placeholder image's 0.127 everywhere), exit 0."""
    out = tmp_path / "s"
    bom = b"\xef\xbb\xbf"
    mesh = _red_triangle(tmp_path, b"\n", **({"obj_head": bom} if where == "tri.obj" else {"mtl_head": bom}))
    code, _, err = cli(["simulate", str(mesh), "--size", "32x16", "--lights", "0", "--out", str(out)])
    one_line_error(code, err, str(tmp_path / where), "byte order mark", command="simulate")
    assert not out.exists()


@pytest.mark.parametrize("command, out", [(["render", "--light", "0,0,200", "--size", "8x8"], "x.png"),
                                          (["export", "--format", "ply"], "x.ply")])
def test_the_results_folders_offered_are_named_as_text_not_a_python_list(session_copy, tmp_path, cli, command, out):
    import shutil
    shutil.rmtree(session_copy / "results")
    code, _, err = cli([command[0], str(session_copy), *command[1:], "--out", str(tmp_path / out)])
    line = one_line_error(code, err, "results", command=command[0])
    assert "ground_truth)" in line and "[" not in line, line


def test_info_of_a_session_the_memory_cannot_hold_is_refused_before_reading_it(session_copy, cli, monkeypatch):
    """``info`` read every pixel with no memory check (an 8192 x 8192 session: about 10 GB), and held every
    texture until the last (60 of them: 48 GB more)."""
    from reflectscan import options
    need = options.session_bytes("info", 32, 16, 5)
    monkeypatch.setattr(options, "available_memory", lambda: need - 1)
    code, _, err = cli(["info", str(session_copy)])
    one_line_error(code, err, str(session_copy), "32x16", "GB of memory", command="info")
    monkeypatch.setattr(options, "available_memory", lambda: need)
    assert cli(["info", str(session_copy)]).code == 0


def test_checking_every_pixel_holds_one_texture_at_a_time(session_copy, monkeypatch):
    session = Session.open(session_copy)
    held = []
    real = Session.texture

    def texture(self, light):
        held.append(len(self._textures))
        return real(self, light)

    monkeypatch.setattr(Session, "texture", texture)
    session.validate_pixels()
    assert len(held) == 5 and max(held) == 0


def _dotdot_entry(session: Path) -> None:
    m = json.loads((session / "session.json").read_text())
    m["textures"][0]["file"] = "textures/../textures/light_00.exr"
    (session / "session.json").write_text(json.dumps(m))


def test_a_manifest_path_going_back_through_a_link_is_refused_naming_both_files(session_copy, cli):
    """``textures`` a link into ``store/tex``: ``textures/../textures/light_00.exr`` was read (by name) as
    ``store/tex/light_00.exr``; the system, and other labs' readers, open ``store/textures/light_00.exr``."""
    import shutil
    (session_copy / "store").mkdir()
    shutil.move(session_copy / "textures", session_copy / "store" / "tex")
    (session_copy / "textures").symlink_to("store/tex")
    shutil.copytree(session_copy / "store" / "tex", session_copy / "store" / "textures")   # another capture there
    _dotdot_entry(session_copy)
    code, _, err = cli(["info", str(session_copy)])
    one_line_error(code, err, str(session_copy / "session.json"), "through a symbolic link",
                   str(session_copy.resolve() / "store" / "textures" / "light_00.exr"), command="info")


def test_a_manifest_path_going_out_and_back_in_without_a_link_still_reads(session_copy, cli):
    _dotdot_entry(session_copy)
    assert cli(["info", str(session_copy)]).code == 0


def test_info_says_which_selected_lights_were_not_captured(session_copy, cli):
    """A ``selection.json`` from another session (or edited) naming lights not captured: ``info`` printed it as
    fine, and only ``estimate`` refused it."""
    (session_copy / "selection.json").write_text(json.dumps({"lights": [0, 7, 5, 9]}))
    ran = cli(["info", str(session_copy)])
    assert ran.code == 0, ran.err
    line = next(x for x in ran.out.splitlines() if x.startswith("selection"))
    assert line == "selection lights 0, 7, 5, 9 (not captured: 7, 9; estimate refuses such a selection)"


@pytest.mark.parametrize("encoding", ["utf-16", "utf-16-le", "utf-16-be"])
def test_a_manifest_in_utf16_is_named_so(session_copy, cli, encoding):
    """Another lab's tool on Windows wrote ``session.json`` as UTF-16: with a byte order mark it read "is not UTF-8
    text", without one (big-endian) as UTF-8 with NULs, "Expecting value at line 1, column 1"."""
    manifest = session_copy / "session.json"
    manifest.write_bytes(manifest.read_text(encoding="utf-8").encode(encoding))
    code, _, err = cli(["info", str(session_copy)])
    one_line_error(code, err, str(manifest), "UTF-16", "save it as UTF-8", command="info")


@pytest.mark.parametrize("command", [["info"], ["estimate"], ["select"],
                                     ["export", "--format", "ply", "--out", "x.ply"]])
def test_a_session_larger_than_any_command_holds_is_refused_before_the_work(session_copy, cli, command):
    """A 16384 x 8192 manifest (another lab's panorama scanner): one line naming session.json and the limit,
    before a pixel is read ("16384 x 8192 pixels is more than 67108864" named no limit of ours)."""
    manifest = session_copy / "session.json"
    m = json.loads(manifest.read_text())
    m["width"], m["height"] = 16384, 8192
    manifest.write_text(json.dumps(m))
    code, _, err = cli([command[0], str(session_copy), *command[1:]])
    one_line_error(code, err, str(manifest), "16384 x 8192", "more than the 8192 x 8192", command=command[0])


@pytest.mark.parametrize("argv, out", [(["render", "--light", "0,0,200", "--size", "8x8"], "x.png/"),
                                       (["export", "--format", "ply"], "x.ply/"),
                                       (["compare", "results", "ground_truth"], "figs/")])
def test_a_file_to_write_named_with_a_trailing_slash_is_refused(session_copy, tmp_path, cli, argv, out):
    """``render --out x.png/`` (a folder's name) wrote the file ``x.png``; ``compare --out figs/`` wrote
    ``figs.exr`` and ``figs.png`` beside the folder meant."""
    target = out if argv[0] == "compare" else f"{tmp_path}/{out}"
    code, _, err = cli([argv[0], str(session_copy), *argv[1:], "--out", target])
    one_line_error(code, err, "--out", "ends in a slash", command=argv[0])
    assert not list(tmp_path.glob("x.*")) and not list(session_copy.glob("figs*"))
