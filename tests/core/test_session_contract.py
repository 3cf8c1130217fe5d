"""Contract-valid sessions our own simulator never writes: each is read, estimated and summarised as its
equivalent in our own form is (``docs/session_format.md``, "How our reader checks a folder").

The variants are written with plain OpenImageIO and json from a small simulated session.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import OpenImageIO as oiio
import pytest

from core.session import Rig, is_periodic
from core.sim import simulate_session
from reflectscan.cli import main
from tests.core.test_session import oiio_read, oiio_write

W, H = 64, 32
STEP = 360.0 / W


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: Any) -> Path:
    """A 64 x 32 duck with three textures, direct light only (built once; tests copy it)."""
    folder = tmp_path_factory.mktemp("contract") / "duck"
    simulate_session(folder, "duck", size=(W, H), lights=[8, 32, 50], interreflection=False)
    return folder


def copy(simulated: Path, tmp_path: Path, name: str) -> Path:
    shutil.copytree(simulated, tmp_path / name)
    return tmp_path / name


def edit_manifest(folder: Path, **changes: Any) -> dict[str, Any]:
    m = json.loads((folder / "session.json").read_text())
    for k, v in changes.items():
        if k.startswith("rig_"):
            m["rig"][k[4:]] = v
        else:
            m[k] = v
    (folder / "session.json").write_text(json.dumps(m, indent=2))
    return m


def albedo(folder: Path) -> np.ndarray:
    spec, a = oiio_read(folder / "results" / "albedo.exr")
    return a[..., [list(spec.channelnames).index(c) for c in "RGB"]]


def roll_images(folder: Path, shift: int) -> None:
    """Column k of every image becomes column k + shift of the original (np.roll by -shift)."""
    files = [folder / "range.exr", *sorted((folder / "textures").glob("*.exr"))]
    for p in files:
        spec, a = oiio_read(p)
        oiio_write(p, np.ascontiguousarray(np.roll(a, -shift, axis=1)), tuple(spec.channelnames))


# ------------------------------------------------------ column angles that wrap
@pytest.mark.parametrize("angles, periodic", [
    (np.arange(W) * STEP, True),                                  # the simulator's own
    ((np.arange(W) + 5) % W * STEP, True),                        # starts at 28.125, passes 360 -> 0
    (-180.0 + np.arange(W) * STEP, True),
    ((360.0 - np.arange(W) * STEP) % 360.0, True),                # turning the other way, 0, 354.375, ...
    (np.arange(W) * 180.0 / W, False),                            # half a turn
    ((200.0 + np.arange(W) * 180.0 / W) % 360.0, False),          # half a turn through 360 -> 0
])
def test_a_full_turn_is_periodic_whichever_angle_it_starts_at(angles: np.ndarray, periodic: bool) -> None:
    """A list of angles that passes 360 -> 0 on the way (a turn started at 28 degrees, written modulo 360)
    covers the same full turn as the {start, step} form; is_periodic measured the span as last minus first
    angle (-5.6 degrees) and called it open, so the mesh and the normal windows did not wrap."""
    rig = Rig.from_dict({"type": "cylindrical", "column_angles_deg": [float(a) for a in angles],
                         "camera_head_mm": [0.0, 0.0, 500.0], "lights_head_mm": [[0.0, 0.0, 480.0]],
                         "light_intensity": 1000.0}, W)
    assert is_periodic(rig) is periodic


def test_angles_listed_modulo_360_estimate_as_the_start_step_form(simulated: Path, tmp_path: Path) -> None:
    """The same rolled images, with the angles once as {start: 28.125, step} and once as the list of the
    same angles modulo 360 (both the contract's forms): the albedo must be the same.  The list form lost
    the wrap of the mesh across its first and last column, and its albedo differed by up to 0.34 there."""
    a = copy(simulated, tmp_path, "step")
    roll_images(a, 5)
    edit_manifest(a, rig_column_angles_deg={"start": 5 * STEP, "step": STEP})
    b = copy(a, tmp_path, "list")
    edit_manifest(b, rig_column_angles_deg=[float((k + 5) % W * STEP) for k in range(W)])
    for f in (a, b):
        assert main(["estimate", str(f), "--method", "conventional"]) == 0
    ra, rb = albedo(a), albedo(b)
    assert np.array_equal(np.isnan(ra), np.isnan(rb))
    np.testing.assert_allclose(rb[np.isfinite(rb)], ra[np.isfinite(ra)], atol=1e-5)


# ----------------------------------------------------------- files the contract does not name
def test_info_ignores_a_folder_the_contract_does_not_name(simulated: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    """"Files other than the ones below may exist and must be ignored": another lab's folder holding an
    albedo.exr of its own (here 10 x 10, channels X, Y, Z) made info refuse the whole session, naming it.
    It is now left out of the results line with a note; results/ and ground_truth/ (the contract's) and a
    folder our estimate wrote (with estimation.json) are still checked."""
    folder = copy(simulated, tmp_path, "s")
    spec, rng = oiio_read(folder / "range.exr")
    oiio_write(folder / "their_maps" / "albedo.exr", np.ascontiguousarray(rng[:10, :10]), ("X", "Y", "Z"))
    (folder / "their_maps" / "notes.txt").write_text("made by another tool")
    capsys.readouterr()
    assert main(["info", str(folder)]) == 0
    out, err = capsys.readouterr()
    results = next(line for line in out.splitlines() if line.startswith("results"))
    assert "their_maps" not in results and "ground_truth" in results
    assert err.count("\n") == 1 and "their_maps/albedo.exr" in err and "ignored" in err
    (folder / "their_maps" / "estimation.json").write_text('{"method": "refined"}')   # now it claims to be ours
    assert main(["info", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "their_maps/albedo.exr" in err
    shutil.rmtree(folder / "their_maps")
    oiio_write(folder / "ground_truth" / "albedo.exr", np.ascontiguousarray(rng[:10, :10]), ("X", "Y", "Z"))
    assert main(["info", str(folder)]) == 2
    assert "ground_truth/albedo.exr" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["range.exr", "textures/light_32.exr"])
def test_a_lossy_exr_that_lost_the_nan_pixels_is_refused_saying_why(simulated: Path, tmp_path: Path, name: str,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """DWAA compresses R, G, B (and Y) lossily: written so, the invalid pixels' NaN come back as values near
    0 (and a range's Y as NaN in only one channel).  Such a file breaks the contract and is refused naming it,
    but the message only said the NaN pattern disagreed; it now also says the compression is lossy."""
    folder = copy(simulated, tmp_path, "s")
    spec, a = oiio_read(folder / name)
    out = oiio.ImageOutput.create(str(folder / name))
    s = oiio.ImageSpec(W, H, 3, oiio.HALF)
    s.channelnames = spec.channelnames
    s.attribute("compression", "dwaa")
    assert out.open(str(folder / name), s) and out.write_image(a)
    out.close()
    capsys.readouterr()
    assert main(["info", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{name}:" in err and "NaN" in err and "lossy" in err and "dwaa" in err


# ------------------------------------------------------------ writing into another lab's session
def test_capturing_a_light_never_writes_over_another_lights_texture(simulated: Path, tmp_path: Path) -> None:
    """Manifest file names are free: here light 32's texture is stored as textures/light_08.exr.  Capturing
    light 8 (scan --resume, the window) wrote its texture to textures/light_08.exr, over light 32's, and listed
    that file for both lights, a manifest the reader then refuses.  The new texture now goes to a name that
    no other light lists and no file holds (an unlisted file, another tool's, is never written over either)."""
    from core.session import Session
    folder = copy(simulated, tmp_path, "s")
    m = json.loads((folder / "session.json").read_text())
    m["textures"] = [e for e in m["textures"] if e["light"] != 8]
    (folder / "textures" / "light_08.exr").unlink()
    (folder / "textures" / "light_32.exr").rename(folder / "textures" / "light_08.exr")
    next(e for e in m["textures"] if e["light"] == 32)["file"] = "textures/light_08.exr"
    (folder / "session.json").write_text(json.dumps(m))
    (folder / "textures" / "light_08-1.exr").write_bytes(b"another tool's file")
    theirs = (folder / "textures" / "light_08.exr").read_bytes()
    s = Session.open(folder)
    before = s.texture(32)
    new = np.where(np.isnan(before), np.nan, 0.25).astype(np.float32)
    written = s.add_texture(8, new)
    assert (folder / "textures" / "light_08.exr").read_bytes() == theirs
    assert (folder / "textures" / "light_08-1.exr").read_bytes() == b"another tool's file"
    assert written.name not in ("light_08.exr", "light_08-1.exr") and written.is_file()
    again = Session.open(folder)
    again.validate_pixels()
    np.testing.assert_array_equal(again.texture(32), before)
    np.testing.assert_array_equal(again.texture(8), new)
    s.add_texture(8, new * 2)                  # capturing light 8 again replaces its own file, not a third one
    assert sorted(p.name for p in (folder / "textures").iterdir()) == sorted(
        ["light_08.exr", "light_08-1.exr", written.name, "light_50.exr"])
    np.testing.assert_array_equal(Session.open(folder).texture(8), new * 2)


@pytest.mark.parametrize("spelling", ["./textures/light_08.exr", "textures//light_08.exr",
                                      "textures/../textures/light_08.exr"])
def test_one_file_listed_for_two_lights_is_refused_however_it_is_spelled(simulated: Path, tmp_path: Path,
                                                                         spelling: str,
                                                                         capsys: pytest.CaptureFixture[str]) -> None:
    """The reader refuses a file listed for two lights, but compared the names as written: light 32 listed
    as "./textures/light_08.exr" beside light 8's "textures/light_08.exr" was accepted (two lights, one
    image), and a new capture of either then wrote over the other's texture."""
    folder = copy(simulated, tmp_path, "s")
    m = json.loads((folder / "session.json").read_text())
    next(e for e in m["textures"] if e["light"] == 32)["file"] = spelling
    (folder / "session.json").write_text(json.dumps(m))
    capsys.readouterr()
    assert main(["info", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "session.json:" in err and "listed for more than one light" in err


def test_a_selection_of_no_light_is_refused_naming_it(simulated: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    """Another lab's selection.json with "lights": [] beside three captured textures: estimate said "no
    captured texture to estimate from", naming the folder, which has three.  It now names selection.json."""
    folder = copy(simulated, tmp_path, "s")
    (folder / "selection.json").write_text('{"lights": []}')
    capsys.readouterr()
    assert main(["estimate", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "selection.json: selects no light" in err and "(captured: 8, 32, 50)" in err
    assert not (folder / "results").exists()


def _png(path: Path, data: np.ndarray, fmt: Any = oiio.UINT8) -> None:
    h, w, c = data.shape
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), oiio.ImageSpec(w, h, c, fmt)) and out.write_image(np.ascontiguousarray(data))
    out.close()


@pytest.mark.parametrize("name, data, fmt, problem", [
    ("specular_status.png", np.ones((H, W, 3), np.uint8), oiio.UINT8, "3 channels"),
    ("specular_status.png", np.ones((H, W, 1), np.uint16), oiio.UINT16, "holds 16-bit samples"),
    ("specular_status.png", np.ones((H // 2, W, 1), np.uint8), oiio.UINT8, f"is {W} x {H // 2}"),
    ("specular_status.png", np.full((H, W, 1), 200, np.uint8), oiio.UINT8, "code 200"),
    ("completed_geometry.png", np.full((H, W, 1), 3, np.uint8), oiio.UINT8, "code 3"),
    ("specular_status.png", None, None, "not a readable image"),
])
def test_a_status_map_that_breaks_the_contract_is_refused_naming_it(simulated: Path, tmp_path: Path, name: str,
                                                                    data: Any, fmt: Any, problem: str,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """specular_status.png is one 8-bit channel of codes 0-4 (completed_geometry.png 0-2).  info, the complete
    check, never read it: a status of another size or not a PNG passed info and then made the window show
    no maps at all; an RGB or 16-bit one, or codes beyond 4, were shown as if valid (a 16-bit 1 read as 0).
    Both info and the maps the window reads (result_maps) now refuse it, naming the file."""
    from core.errors import InvalidSession
    from core.estimation.maps import result_maps
    from core.session import Session
    folder = copy(simulated, tmp_path, "s")
    assert main(["estimate", str(folder), "--method", "conventional"]) == 0
    path = folder / "results" / name
    if data is None:
        path.write_bytes(b"not a png")
    else:
        _png(path, data, fmt)
    capsys.readouterr()
    assert main(["info", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"results/{name}:" in err and problem in err, err
    with pytest.raises(InvalidSession, match=re.escape(problem)):
        result_maps(Session.open(folder), "results")


def test_estimate_never_replaces_a_results_folder_holding_an_image_of_the_manifest(
        simulated: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Manifest paths may lead anywhere inside the folder: here light 8's texture is results/raw/l8.exr.  The
    estimate replaced results/ as a whole and deleted it (info then: "image file is missing").  It now refuses,
    naming the texture, before any work; another results folder works."""
    folder = copy(simulated, tmp_path, "s")
    assert main(["estimate", str(folder), "--method", "conventional"]) == 0
    m = json.loads((folder / "session.json").read_text())
    (folder / "results" / "raw").mkdir()
    (folder / "textures" / "light_08.exr").rename(folder / "results" / "raw" / "l8.exr")
    next(e for e in m["textures"] if e["light"] == 8)["file"] = "results/raw/l8.exr"
    (folder / "session.json").write_text(json.dumps(m))
    before = (folder / "results" / "albedo.exr").read_bytes()
    capsys.readouterr()
    assert main(["estimate", str(folder), "--method", "conventional"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "results/raw/l8.exr" in err and "--results" in err
    assert (folder / "results" / "raw" / "l8.exr").is_file()
    assert (folder / "results" / "albedo.exr").read_bytes() == before
    assert main(["estimate", str(folder), "--method", "conventional", "--results", "mine"]) == 0
    assert main(["info", str(folder)]) == 0


def test_residuals_never_write_over_a_texture_the_manifest_lists(simulated: Path, tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """Light 8's texture listed as results/residuals/light_08.exr (any path inside the folder is valid):
    residuals wrote light 8's residual over it.  It now refuses naming the file, and writes nothing."""
    folder = copy(simulated, tmp_path, "s")
    assert main(["estimate", str(folder), "--method", "conventional"]) == 0
    m = json.loads((folder / "session.json").read_text())
    (folder / "results" / "residuals").mkdir()
    tex = folder / "results" / "residuals" / "light_08.exr"
    (folder / "textures" / "light_08.exr").rename(tex)
    next(e for e in m["textures"] if e["light"] == 8)["file"] = "results/residuals/light_08.exr"
    (folder / "session.json").write_text(json.dumps(m))
    before = tex.read_bytes()
    capsys.readouterr()
    assert main(["residuals", str(folder), "--no-interreflection"]) == 2
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if "error:" in line]      # after the progress lines
    assert len(errors) == 1 and "results/residuals/light_08.exr" in errors[0] and err.endswith(errors[0] + "\n")
    assert tex.read_bytes() == before and sorted(p.name for p in tex.parent.iterdir()) == ["light_08.exr"]
    assert main(["info", str(folder)]) == 0
