"""Session folders: round trip, independent reading, atomic writes, malformed folders.

Malformed folders are written with OpenImageIO and json directly (not with
our writer) and run through ``reflectscan info DIR``: exit code 2 and one line
on stderr naming the offending file and the problem, never a traceback.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from core.errors import InvalidSession
from core.session import Rig, Session, atomic, images
from reflectscan.cli import main
from tests.core.test_consistency import points_on_rays

ROOT = Path(__file__).resolve().parents[2]
REFLECTSCAN = [sys.executable, "-m", "reflectscan"]   # the interpreter running the tests


# ----------------------------------------------------------------- helpers
def oiio_write(path: Path, data: np.ndarray, channels: tuple[str, ...] | None = None,
               fmt=oiio.FLOAT) -> None:
    """Write an image with plain OpenImageIO (an independent writer)."""
    data = np.ascontiguousarray(data)
    h, w, c = data.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    if channels is not None:
        spec.channelnames = channels
    path.parent.mkdir(parents=True, exist_ok=True)
    out = oiio.ImageOutput.create(str(path))
    assert out is not None, oiio.geterror()
    assert out.open(str(path), spec), out.geterror()
    assert out.write_image(data), out.geterror()
    out.close()


def oiio_read(path: Path) -> tuple[oiio.ImageSpec, np.ndarray]:
    """Read an image with plain OpenImageIO: its spec and (H, W, C) float32 pixels."""
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    spec = inp.spec()
    data = inp.read_image(oiio.FLOAT)
    inp.close()
    return spec, np.asarray(data, dtype=np.float32)


def by_name(spec: oiio.ImageSpec, data: np.ndarray, names: str) -> np.ndarray:
    """Pick channels by name from an image read with :func:`oiio_read`."""
    chans = list(spec.channelnames)
    return data[..., [chans.index(n) for n in names]]


def load_manifest(root: Path) -> dict:
    return json.loads((root / "session.json").read_text(encoding="utf-8"))


def save_manifest(root: Path, m: dict) -> None:
    (root / "session.json").write_text(json.dumps(m, indent=1), encoding="utf-8")


def nan_equal(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.array_equal(a, b, equal_nan=True))


# -------------------------------------------------------------- round trip
def test_round_trip_through_our_reader_and_plain_oiio(make_session):
    rng = np.random.default_rng(1)
    w, h = 24, 12
    rig = Rig.load(width=w)
    pts = points_on_rays(rig, h, rng.uniform(0.7, 1.3, (h, w))).astype(np.float32)
    pts[3, 4] = np.nan
    tex = {7: rng.uniform(0, 2, (h, w, 3)).astype(np.float32),
           31: rng.uniform(0, 2, (h, w, 3)).astype(np.float32)}
    for img in tex.values():
        img[3, 4] = np.nan
    s = make_session(width=w, height=h, points=pts, textures=tex,
                     object_info={"name": "noise", "source": "tests"})

    # our reader
    r = Session.open(s.root)
    assert (r.width, r.height) == (w, h)
    assert r.lights == [7, 31]
    assert nan_equal(r.points, pts)
    assert r.valid.sum() == h * w - 1 and not r.valid[3, 4]
    for light, img in tex.items():
        got = r.texture(light)
        assert got.dtype == np.float32 and nan_equal(got, img)
    np.testing.assert_allclose(r.rig.column_angles_deg, rig.column_angles_deg)
    np.testing.assert_array_equal(r.rig.lights_head, rig.lights_head)

    # an independent reader: json + OpenImageIO, channels by name
    m = load_manifest(s.root)
    assert m["format"] == "reflectscan.session" and m["version"] == 1 and m["units"] == "mm"
    assert (m["width"], m["height"]) == (w, h)
    assert m["object"] == {"name": "noise", "source": "tests"}
    assert m["textures"] == [{"light": 7, "file": "textures/light_07.exr"},
                             {"light": 31, "file": "textures/light_31.exr"}]
    assert len(m["rig"]["lights_head_mm"]) == 60
    spec, data = oiio_read(s.root / m["range"])
    assert sorted(spec.channelnames) == ["X", "Y", "Z"]
    assert (spec.width, spec.height) == (w, h) and str(spec.format) == "float"
    assert nan_equal(by_name(spec, data, "XYZ"), pts)
    for e in m["textures"]:
        spec, data = oiio_read(s.root / e["file"])
        assert sorted(spec.channelnames) == ["B", "G", "R"]
        assert (spec.width, spec.height) == (w, h)
        assert nan_equal(by_name(spec, data, "RGB"), tex[e["light"]])


def test_reads_a_folder_written_by_another_lab(tmp_path):
    """Half floats, extra channels, listed column angles and extra files are all fine."""
    w, h = 8, 4
    rig = Rig.load(width=w)
    angles = [10.0 + 45.0 * k for k in range(w)]
    m = {"format": "reflectscan.session", "version": 1, "units": "mm", "width": w, "height": h,
         "rig": {**rig.to_dict(), "column_angles_deg": angles},
         "range": "range.exr", "textures": [{"light": 59, "file": "tex/under_light_59.exr"}],
         "their_key": {"operator": "A. N. Other"}}
    root = tmp_path / "foreign"
    root.mkdir()
    save_manifest(root, m)
    # points on their rays at the listed angles (a range of another rig is refused)
    t = np.linspace(0.8, 0.9, h * w).reshape(h, w)
    pts = points_on_rays(Rig.from_dict(m["rig"], w), h, t).astype(np.float32)
    # written in the order Z, Y, X: EXR sorts them anyway, readers go by name
    oiio_write(root / "range.exr", pts[..., ::-1].copy(), ("Z", "Y", "X"))
    rgba = np.concatenate([np.abs(pts) / 1000, np.ones((h, w, 1), np.float32)], axis=-1)
    oiio_write(root / "tex" / "under_light_59.exr", rgba, ("R", "G", "B", "A"), fmt=oiio.HALF)
    (root / "notes.txt").write_text("ignore me")
    (root / ".tmp-range.exr.abc.exr").write_bytes(b"half-written junk")

    s = Session.open(root)
    np.testing.assert_array_equal(s.points, pts)
    np.testing.assert_allclose(s.texture(59), np.abs(pts) / 1000, rtol=1e-3)  # half precision
    np.testing.assert_allclose(s.rig.column_angles_deg, angles)
    # the camera of column 2 (100 degrees) by the contract's rotation
    phi = np.deg2rad(100.0)
    np.testing.assert_allclose(s.rig.camera_world()[2], [500 * np.sin(phi), 0, 500 * np.cos(phi)])


def test_rewriting_the_manifest_keeps_unknown_keys(make_session):
    s = make_session(lights=(3,))
    m = load_manifest(s.root)
    m["lab"] = {"name": "elsewhere", "ids": [1, 2]}
    m["rig"]["their_calibration"] = {"date": "2026-01-01"}
    m["textures"][0]["exposure_ms"] = 12.5
    save_manifest(s.root, m)

    r = Session.open(s.root)
    r.add_texture(9, s.texture(3))
    r.write_selection({"lights": [3, 9]})
    m2 = load_manifest(s.root)
    assert m2["lab"] == {"name": "elsewhere", "ids": [1, 2]}
    assert m2["rig"]["their_calibration"] == {"date": "2026-01-01"}
    # our own extra rig keys survive too
    for key in ("range_rows_mm", "sensor_full_scale", "panel", "mover_xy_mm", "name"):
        assert m2["rig"][key] == m["rig"][key]
    assert m2["rig"]["column_angles_deg"] == m["rig"]["column_angles_deg"]
    assert [e["light"] for e in m2["textures"]] == [3, 9]
    assert Session.open(s.root).selection()["lights"] == [3, 9]


def test_replacing_a_texture_keeps_one_entry(make_session):
    s = make_session(lights=(5,))
    brighter = s.texture(5) * 2
    s.add_texture(5, brighter)
    r = Session.open(s.root)
    assert r.lights == [5]
    assert nan_equal(r.texture(5), brighter)


# ---------------------------------------------------------- atomic writes
def no_tmp_left(folder: Path) -> bool:
    return not [p for p in folder.rglob("*") if p.name.startswith(atomic.TMP_PREFIX)]


def test_a_failing_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "data.bin"
    target.write_bytes(b"old content")
    with pytest.raises(RuntimeError, match="disk full"), atomic.atomic_path(target) as tmp:
        tmp.write_bytes(b"new cont")          # half of the new content...
        raise RuntimeError("disk full")       # ...then the writer fails
    assert target.read_bytes() == b"old content"
    assert no_tmp_left(tmp_path)


def test_a_failing_manifest_write_keeps_the_old_manifest(make_session):
    s = make_session(lights=(0,))
    before = (s.root / "session.json").read_bytes()
    s.manifest["bad"] = {1, 2}                    # a set is not JSON
    with pytest.raises(TypeError):
        s.save_manifest()
    assert (s.root / "session.json").read_bytes() == before
    assert no_tmp_left(s.root)


def test_a_rejected_texture_changes_nothing(make_session):
    s = make_session(lights=(0,))
    before = (s.root / "session.json").read_bytes()
    with pytest.raises(ValueError, match="texture of light 4"):
        s.add_texture(4, np.zeros((s.height + 1, s.width, 3), np.float32))
    assert (s.root / "session.json").read_bytes() == before
    assert not (s.root / "textures" / "light_04.exr").exists()
    assert no_tmp_left(s.root)


_KILLED_WRITER = """
import sys, numpy as np
from core.session import images
target, n = sys.argv[1], int(sys.argv[2])
imgs = [np.full((n, n, 3), v, np.float32) for v in (1.0, 2.0)]
print("ready", flush=True)
i = 0
while True:
    images.write_exr(target, imgs[i % 2], ("R", "G", "B"))
    i += 1
"""


def test_a_killed_writer_never_leaves_a_half_written_image(tmp_path):
    """SIGKILL in the middle of a stream of rewrites: the target is always complete."""
    target = tmp_path / "t.exr"
    images.write_exr(target, np.zeros((4, 4, 3), np.float32), ("R", "G", "B"))
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_WRITER, str(target), "400"],
                            cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.5)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        proc.stdout.close()
    data = images.read_channels(target, ("R", "G", "B"))
    assert data.shape in {(4, 4, 3), (400, 400, 3)}
    assert len(np.unique(data)) == 1 and float(data.flat[0]) in {0.0, 1.0, 2.0}
    # at most one hidden temporary is left, and readers ignore it
    assert len(list(tmp_path.glob(atomic.TMP_PREFIX + "*"))) <= 1


# ------------------------------------------------------------ result maps
def test_result_maps_are_loaded_lazily(make_session):
    s = make_session(lights=(0,))
    assert s.maps("results").exists() is False and s.result_folders() == []
    rng = np.random.default_rng(2)
    albedo = rng.uniform(0, 1, (s.height, s.width, 3)).astype(np.float32)
    rough = rng.uniform(0.05, 0.4, (s.height, s.width)).astype(np.float32)
    s.maps("results").write(albedo=albedo, roughness=rough)

    maps = Session.open(s.root).maps("results")
    assert maps.exists() and maps._cache == {}            # nothing read yet
    np.testing.assert_array_equal(maps.roughness, rough)
    assert set(maps._cache) == {"roughness"}              # only what was asked for
    np.testing.assert_array_equal(maps.albedo, albedo)
    assert maps.specular is None
    assert s.result_folders() == ["results"]
    # a map of the wrong size is refused when it is loaded, naming the file
    oiio_write(s.root / "results" / "specular.exr", np.zeros((2, 2, 3), np.float32), ("R", "G", "B"))
    with pytest.raises(InvalidSession, match=r"specular\.exr: is 2x2 pixels"):
        _ = Session.open(s.root).maps("results").specular


@pytest.mark.parametrize("key, make, problem", [
    ("albedo", lambda a: np.where(np.isnan(a), a, np.inf), r"albedo\.exr: holds infinite values"),
    ("albedo", lambda a: a - 2.0, r"albedo\.exr: holds albedo down to -[12]"),
    ("specular", lambda a: a - 5.0, r"specular\.exr: holds specular down to -5"),
    ("roughness", lambda a: -a, r"roughness\.exr: holds roughness down to -0\.\d+ in 100 % of its values: sigma "
                                r"is not negative"),
])
def test_result_maps_with_impossible_values_are_refused_naming_the_file(make_session, key, make, problem):
    """fuzz2: only the header of a map was checked; inf, negative reflectance and sigma < 0 were rendered
    (sigma 0 reads: a lab's ground truth may say so beside Ks = 0)."""
    s = make_session(lights=(0,))
    rng = np.random.default_rng(3)
    good = {"albedo": rng.uniform(0, 1, (s.height, s.width, 3)), "specular": rng.uniform(0, 1, (s.height, s.width, 3)),
            "roughness": rng.uniform(0.05, 0.4, (s.height, s.width))}
    s.maps("results").write(**{k: v.astype(np.float32) for k, v in good.items()})
    s.maps("results").write(**{key: make(good[key]).astype(np.float32)})
    maps = Session.open(s.root).maps("results")
    with pytest.raises(InvalidSession, match=problem):
        getattr(maps, key)
    for other in set(good) - {key}:
        assert getattr(maps, other) is not None       # the others still read


# ------------------------------------------------------- malformed folders
def _manifest_edit(edit: Callable[[dict], None]) -> Callable[[Path], None]:
    def breaker(root: Path) -> None:
        m = load_manifest(root)
        edit(m)
        save_manifest(root, m)
    return breaker


def _range_image(make: Callable[[np.ndarray], np.ndarray], channels=("X", "Y", "Z"),
                 fmt=oiio.FLOAT) -> Callable[[Path], None]:
    def breaker(root: Path) -> None:
        pts = images.read_channels(root / "range.exr", ("X", "Y", "Z"))
        (root / "range.exr").unlink()
        oiio_write(root / "range.exr", make(pts), channels, fmt)
    return breaker


def _texture_image(make: Callable[[np.ndarray], np.ndarray]) -> Callable[[Path], None]:
    def breaker(root: Path) -> None:
        p = root / "textures" / "light_05.exr"
        img = images.read_channels(p, ("R", "G", "B"))
        oiio_write(p, make(img), ("R", "G", "B"))
    return breaker


def _png_renamed(root: Path) -> None:
    p = root / "textures" / "light_05.exr"
    p.unlink()
    png = root / "tmp.png"
    oiio_write(png, np.full((16, 32, 3), 128, np.uint8), None, oiio.UINT8)
    png.rename(p)


def _tiff_renamed(root: Path) -> None:
    """A float TIFF with the right channels, size and NaN pattern, named .exr."""
    p = root / "textures" / "light_05.exr"
    img = images.read_channels(p, ("R", "G", "B"))
    p.unlink()
    tif = root / "tmp.tif"
    oiio_write(tif, img, ("R", "G", "B"))
    tif.rename(p)


def _manifest_text(edit: Callable[[str], str]) -> Callable[[Path], None]:
    def breaker(root: Path) -> None:
        p = root / "session.json"
        text = p.read_text(encoding="utf-8")
        new = edit(text)
        assert new != text, "the edit changed nothing"
        p.write_text(new, encoding="utf-8")
    return breaker


def _truncate(root: Path) -> None:
    p = root / "range.exr"
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


def _symlink_out(root: Path) -> None:
    """textures/light_05.exr becomes a link to a file outside the folder."""
    outside = root.parent / "outside.exr"
    p = root / "textures" / "light_05.exr"
    p.rename(outside)
    p.symlink_to(outside)


def _nan_some_channels(img: np.ndarray) -> np.ndarray:
    img = img.copy()
    img[5, 6, 1] = np.nan
    return img


def _nan_moved(img: np.ndarray) -> np.ndarray:
    img = img.copy()
    img[5, 6] = np.nan          # a valid pixel of the range turned invalid
    return img


def _set(*keys: str, value) -> Callable[[dict], None]:
    def edit(m: dict) -> None:
        d = m
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value
    return edit


def _delete(*keys: str) -> Callable[[dict], None]:
    def edit(m: dict) -> None:
        d = m
        for k in keys[:-1]:
            d = d[k]
        del d[keys[-1]]
    return edit


def _duplicate_texture(m: dict) -> None:
    m["textures"].append({"light": 5, "file": "textures/light_05_again.exr"})


# (id, breaker, offending file, pattern of the problem)
MALFORMED = [
    ("missing-manifest", lambda r: (r / "session.json").unlink(), "session.json", r"manifest is missing"),
    ("missing-range", lambda r: (r / "range.exr").unlink(), "range.exr", r"missing"),
    ("missing-texture", lambda r: (r / "textures" / "light_05.exr").unlink(), "light_05.exr", r"missing"),
    ("wrong-format", _manifest_edit(_set("format", value="someone.else")), "session.json", r"format"),
    ("wrong-version", _manifest_edit(_set("version", value=2)), "session.json", r"version 2"),
    ("malformed-json", lambda r: (r / "session.json").write_text('{"format": "reflectscan.session",'),
     "session.json", r"not valid JSON.*line"),
    ("not-utf8", lambda r: (r / "session.json").write_bytes(b'{"format": "\xff\xfe"}'), "session.json", r"UTF-8"),
    ("manifest-not-object", lambda r: (r / "session.json").write_text("[1, 2]"), "session.json", r"object"),
    ("range-channels-RGB", _range_image(lambda p: p, ("R", "G", "B")), "range.exr", r"channels.*missing"),
    ("range-size", _range_image(lambda p: p[:-2]), "range.exr", r"32x14 pixels.*32x16"),
    ("texture-size", _texture_image(lambda t: t[:, :-1]), "light_05.exr", r"31x16 pixels"),
    ("range-uint32", _range_image(lambda p: np.nan_to_num(np.abs(p)).astype(np.uint32), fmt=oiio.UINT),
     "range.exr", r"uint.*expected float"),
    ("texture-png-renamed", _png_renamed, "light_05.exr", r"png file named \.exr"),
    ("texture-nan-pattern", _texture_image(_nan_moved), "light_05.exr", r"NaN pattern disagrees.*1 pixel"),
    ("texture-nan-some-channels", _texture_image(_nan_some_channels), "light_05.exr", r"NaN in only some of R, G, B"),
    ("range-nan-some-channels", _range_image(_nan_some_channels), "range.exr", r"NaN in only some of X, Y, Z"),
    ("range-infinite", _range_image(lambda p: np.where(np.isnan(p), p, np.inf)), "range.exr", r"infinite"),
    ("absolute-path", _manifest_edit(_set("range", value="/etc/range.exr")), "session.json", r"absolute"),
    ("dotdot-path", _manifest_edit(lambda m: m["textures"][0].update(file="../elsewhere/light_05.exr")),
     "session.json", r"leaves the session folder"),
    ("light-outside-candidates", _manifest_edit(lambda m: m["textures"][0].update(light=60)),
     "session.json", r"light 60.*0\.\.59"),
    ("negative-light", _manifest_edit(lambda m: m["textures"][0].update(light=-1)),
     "session.json", r"light -1.*0\.\.59"),
    ("duplicate-texture", _manifest_edit(_duplicate_texture), "session.json", r"light 5 .*more than one"),
    ("textures-not-list", _manifest_edit(_set("textures", value={"5": "x"})), "session.json",
     r"'textures' must be a list"),
    ("rig-no-lights", _manifest_edit(_delete("rig", "lights_head_mm")), "session.json", r"lights_head_mm"),
    ("rig-empty-lights", _manifest_edit(_set("rig", "lights_head_mm", value=[])), "session.json", r"at least one"),
    ("rig-bad-light", _manifest_edit(lambda m: m["rig"]["lights_head_mm"].__setitem__(2, ["a", 2.0, 3.0])),
     "session.json", r"lights_head_mm must hold numbers"),
    ("rig-bad-camera", _manifest_edit(_set("rig", "camera_head_mm", value=[0.0, 500.0])),
     "session.json", r"camera_head_mm must have shape \(3,\), got \(2,\)"),
    ("rig-angles-length", _manifest_edit(_set("rig", "column_angles_deg", value=[0.0] * 31)),
     "session.json", r"31 angles for width 32"),
    ("rig-ragged-lights", _manifest_edit(lambda m: m["rig"]["lights_head_mm"].__setitem__(2, [1.0])),
     "session.json", r"lights_head_mm must hold numbers in shape \(60, 3\)"),
    ("rig-angles-no-step", _manifest_edit(_set("rig", "column_angles_deg", value={"start": 0.0})),
     "session.json", r"'start' and 'step'"),
    ("rig-not-object", _manifest_edit(_set("rig", value="cyberware")), "session.json", r"JSON object"),
    ("rig-bad-intensity", _manifest_edit(_set("rig", "light_intensity", value=-5)), "session.json", r"positive"),
    ("width-float", _manifest_edit(_set("width", value=32.5)), "session.json", r"'width' must be a positive integer"),
    ("width-string", _manifest_edit(_set("width", value="32")), "session.json", r"'width' must be a positive integer"),
    ("height-zero", _manifest_edit(_set("height", value=0)), "session.json", r"'height' must be a positive integer"),
    ("range-truncated", _truncate, "range.exr", r"truncated or corrupt file: \w+"),
    ("texture-garbage", lambda r: (r / "textures" / "light_05.exr").write_bytes(b"\x76\x2f\x31\x01" + b"\0" * 40),
     "light_05.exr", r"not a readable image"),
    ("units", _manifest_edit(_set("units", value="inch")), "session.json", r"units 'inch'"),
    ("light-bool", _manifest_edit(lambda m: m["textures"][0].update(light=True)),
     "session.json", r"textures\[0\] must be"),
    ("range-is-folder", lambda r: ((r / "range.exr").unlink(), (r / "range.exr").mkdir()),
     "range.exr", r"is a folder"),
    ("selection-bad-json", lambda r: (r / "selection.json").write_text("{lights: [1]}"),
     "selection.json", r"not valid JSON"),
    ("selection-no-lights", lambda r: (r / "selection.json").write_text('{"chosen": [5]}'),
     "selection.json", r"'lights' list"),
    ("range-not-string", _manifest_edit(_set("range", value=["range.exr"])), "session.json", r"'range' must name"),
    ("same-file-twice", _manifest_edit(lambda m: m["textures"][1].update(file=m["textures"][0]["file"])),
     "session.json", r"light_00\.exr' is listed for more than one light"),
    ("symlink-out", _symlink_out, "session.json", r"leads outside the session folder"),
    ("selection-bad-light", lambda r: (r / "selection.json").write_text('{"lights": [5, 99]}'),
     "selection.json", r"light 99"),
    # issue 13: strict JSON, types, sizes, special files, degenerate data
    ("manifest-nan", _manifest_text(lambda t: t.replace('"light_intensity": 250000.0', '"light_intensity": NaN')),
     "session.json", r"NaN is not valid JSON"),
    ("manifest-infinity", _manifest_text(lambda t: t.replace('"units": "mm"', '"units": "mm", "x": -Infinity')),
     "session.json", r"Infinity is not valid JSON"),
    ("manifest-deep", _manifest_text(lambda t: t[:-2] + ', "deep": ' + "[" * 100000 + "]" * 100000 + "}\n"),
     "session.json", r"nested too deeply"),
    ("manifest-duplicate-key", _manifest_text(lambda t: t.replace('"units": "mm"', '"units": "mm", "units": "mm"')),
     "session.json", r"key 'units' appears twice"),
    ("manifest-huge", lambda r: (r / "session.json").write_bytes(b" " * (17 * 1024 * 1024)),
     "session.json", r"larger than 16 MB"),
    ("manifest-fifo", lambda r: ((r / "session.json").unlink(), os.mkfifo(r / "session.json")),
     "session.json", r"not a regular file"),
    ("texture-fifo", lambda r: ((r / "textures" / "light_05.exr").unlink(), os.mkfifo(r / "textures" / "light_05.exr")),
     "light_05.exr", r"not a regular file"),
    ("version-true", _manifest_edit(_set("version", value=True)), "session.json", r"version True"),
    ("width-absurd", _manifest_edit(_set("width", value=10**30)), "session.json", r"'width' .* larger than"),
    ("size-absurd", _manifest_edit(lambda m: m.update(width=60000, height=60000)), "session.json", r"more than"),
    ("rig-step-text-nan", _manifest_edit(_set("rig", "column_angles_deg", value={"start": 0, "step": "nan"})),
     "session.json", r"'start' and 'step'"),
    ("rig-step-zero", _manifest_edit(_set("rig", "column_angles_deg", value={"start": 0, "step": 0})),
     "session.json", r"step must be non-zero"),
    ("rig-step-bool", _manifest_edit(_set("rig", "column_angles_deg", value={"start": 0, "step": True})),
     "session.json", r"'start' and 'step'"),
    ("rig-camera-bools", _manifest_edit(_set("rig", "camera_head_mm", value=[True, 0, 500])),
     "session.json", r"camera_head_mm must hold numbers"),
    ("rig-camera-strings", _manifest_edit(_set("rig", "camera_head_mm", value=["0", "0", "500"])),
     "session.json", r"camera_head_mm must hold numbers"),
    ("rig-full-scale-negative", _manifest_edit(_set("rig", "sensor_full_scale", value=-2)),
     "session.json", r"sensor_full_scale -?[0-9.]+: outside 1e-30"),
    ("rig-full-scale-zero", _manifest_edit(_set("rig", "sensor_full_scale", value=0)),
     "session.json", r"sensor_full_scale -?[0-9.]+: outside 1e-30"),
    ("rig-mover-table", _manifest_edit(_set("rig", "mover_xy_mm", value=[[0, 0]])),
     "session.json", r"mover_xy_mm must have shape \(60, 2\)"),
    ("rig-rows-upside-down", _manifest_edit(_set("rig", "range_rows_mm", value={"top": -150, "bottom": 150})),
     "session.json", r"range_rows_mm.top must be above"),
    ("range-nul-path", _manifest_edit(_set("range", value="range\u0000.exr")), "session.json", r"NUL"),
    ("range-empty-path", _manifest_edit(_set("range", value="")), "session.json", r"names no file"),
    ("range-all-nan", _range_image(lambda p: np.full_like(p, np.nan)), "range.exr", r"no valid range pixel"),
    ("range-all-zero", _range_image(lambda p: np.where(np.isnan(p), p, 0.0)), "range.exr", r"same place"),
    ("range-far", _range_image(lambda p: p * 1e4), "range.exr", r"beyond"),
    ("texture-negative", _texture_image(lambda t: t - 5.0), "light_05.exr", r"negative radiance"),
    ("texture-infinite", _texture_image(lambda t: np.where(np.isnan(t), t, np.inf)), "light_05.exr", r"infinite"),
    ("texture-tiff-renamed", _tiff_renamed, "light_05.exr", r"tiff file named \.exr"),
    ("selection-light-true", lambda r: (r / "selection.json").write_text('{"lights": [true]}'),
     "selection.json", r"light True"),
    ("selection-nan", lambda r: (r / "selection.json").write_text('{"lights": [5], "x": NaN}'),
     "selection.json", r"NaN is not valid JSON"),
    ("selection-fifo", lambda r: os.mkfifo(r / "selection.json"), "selection.json", r"not a regular file"),
    # fuzz2: a link loop made Path.resolve() raise RuntimeError (a traceback)
    ("range-symlink-loop", lambda r: ((r / "range.exr").unlink(), (r / "range.exr").symlink_to("range.exr")),
     "range.exr", r"symbolic link that loops"),
    ("texture-symlink-loop", lambda r: ((r / "textures" / "light_05.exr").unlink(),
                                        (r / "textures" / "light_05.exr").symlink_to("light_05.exr")),
     "light_05.exr", r"symbolic link that loops"),
    # fuzz4: an integer beyond the range of a float (10**400) made float() raise OverflowError (a traceback)
    ("rig-intensity-huge-int", _manifest_text(lambda t: t.replace('"light_intensity": 250000.0',
                                                                 '"light_intensity": 1' + "0" * 400)),
     "session.json", r"holds the number 100000000000\.\.\. \(401 characters\), beyond the range of a 64-bit float"),
    ("rig-step-huge-int", _manifest_edit(_set("rig", "column_angles_deg", value={"start": 0, "step": 10**330})),
     "session.json", r"beyond the range of a 64-bit float"),
    ("manifest-huge-float", _manifest_text(lambda t: t.replace('"units": "mm"', '"units": "mm", "x": [-1e400]')),
     "session.json", r"holds the number -1e400, beyond"),
    ("selection-huge-int", lambda r: (r / "selection.json").write_text('{"lights": [5], "x": ' + "9" * 5000 + "}"),
     "selection.json", r"\(5000 characters\), beyond the range"),
]


@pytest.fixture
def broken_session(make_session):
    def make(breaker: Callable[[Path], None]) -> Path:
        s = make_session(lights=(0, 5))
        breaker(s.root)
        return s.root
    return make


def check_one_line_error(code: int, err: str, filename: str, problem: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip("\n").split("\n")
    assert len(lines) == 1, f"expected one line, got {lines}"
    line = lines[0]
    assert line.startswith("reflectscan info: error: "), line
    assert filename in line, f"{filename!r} not named in {line!r}"
    assert re.search(problem, line), f"{problem!r} not in {line!r}"


@pytest.mark.parametrize("breaker, filename, problem",
                         [pytest.param(*m[1:], id=m[0]) for m in MALFORMED])
def test_info_refuses_a_malformed_folder_in_one_line(broken_session, capfd, breaker, filename, problem):
    root = broken_session(breaker)
    code = main(["info", str(root)])
    out, err = capfd.readouterr()
    check_one_line_error(code, err, filename, problem)
    assert out == ""


@pytest.mark.parametrize("kind", ["missing-manifest", "texture-nan-pattern", "range-truncated", "dotdot-path"])
def test_info_refuses_a_malformed_folder_from_the_shell(broken_session, kind):
    _, breaker, filename, problem = next(m for m in MALFORMED if m[0] == kind)
    root = broken_session(breaker)
    r = subprocess.run([*REFLECTSCAN, "info", str(root)], capture_output=True, text=True, timeout=60)
    check_one_line_error(r.returncode, r.stderr, filename, problem)


def test_info_on_a_file_or_nothing(tmp_path, capfd):
    (tmp_path / "a.txt").write_text("x")
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    for target, problem in ((tmp_path / "a.txt", "is a file, not a session folder"),
                            (tmp_path / "nope", "does not exist"), (tmp_path / "loop", "is not a folder")):
        code = main(["info", str(target)])
        check_one_line_error(code, capfd.readouterr().err, target.name, problem)


def test_info_summarises_a_valid_session(make_session, capfd):
    s = make_session(lights=(0, 5, 27))
    s.write_selection({"lights": [5, 27]})
    code = main(["info", str(s.root)])
    out, err = capfd.readouterr()
    assert code == 0 and err == ""
    valid = int(np.count_nonzero(s.valid))
    assert valid == 32 * 14 - 11        # rows 1..14 valid, minus row 1 at every third column
    assert f"({valid})" in out
    assert "captured  3 light(s): 0, 5, 27" in out
    assert "selection lights 5, 27" in out
    assert "60 candidate lights" in out


def test_info_shows_a_free_form_object_entry(make_session, capfd):
    s = make_session(lights=(0,))
    _manifest_edit(_set("object", value="a wooden duck"))(s.root)
    assert main(["info", str(s.root)]) == 0
    assert "object    a wooden duck" in capfd.readouterr().out


def test_malformed_kinds_are_many_and_distinct():
    ids = [m[0] for m in MALFORMED]
    assert len(set(ids)) == len(ids) >= 14


@pytest.mark.parametrize("kind", ["missing-manifest", "range-size"])
def test_session_open_raises_invalid_session_with_the_path(broken_session, kind):
    _, breaker, filename, _ = next(m for m in MALFORMED if m[0] == kind)
    root = broken_session(breaker)
    with pytest.raises(InvalidSession) as e:
        Session.open(root)
    assert e.value.path.name == filename and e.value.path.parent == root


def test_copy_of_a_session_opens_elsewhere(make_session, tmp_path):
    """Paths are relative: a moved folder is still a valid session."""
    s = make_session(lights=(5,))
    moved = tmp_path / "moved"
    shutil.copytree(s.root, moved)
    assert nan_equal(Session.open(moved).texture(5), s.texture(5))


def test_a_path_that_goes_out_and_back_in_stays_inside(make_session, capfd):
    s = make_session(lights=(0, 5))
    m = load_manifest(s.root)
    m["textures"][1]["file"] = "textures/../textures/light_05.exr"
    m["range"] = "./range.exr"
    save_manifest(s.root, m)
    s2 = Session.open(s.root)
    assert np.array_equal(np.isnan(s2.texture(5)), np.isnan(s.texture(5)))
    assert main(["info", str(s.root)]) == 0, capfd.readouterr().err


def test_every_json_we_write_is_strict(make_session):
    s = make_session(lights=(0,))
    s.manifest["note"] = float("nan")
    with pytest.raises(ValueError):
        s.save_manifest()
    json.loads((s.root / "session.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} written"))


def test_roughness_zero_beside_no_lobe_reads(make_session):
    """A lab's ground truth may give sigma 0 where Ks is 0 (a Lambertian object): it reads."""
    s = make_session(lights=(0,))
    z = np.zeros((s.height, s.width), np.float32)
    s.maps("results").write(albedo=np.full((s.height, s.width, 3), 0.5, np.float32),
                            specular=np.zeros((s.height, s.width, 3), np.float32), roughness=z)
    assert float(np.nanmax(Session.open(s.root).maps("results").roughness)) == 0.0


def test_a_few_odd_pixels_of_an_estimate_do_not_refuse_the_map(make_session):
    """An estimate may leave an odd pixel below -0.25 (the 256 x 128 duck: 11 of 24670 at -0.83, which
    made `make run` fail at its render); a map is refused only when more than 1 % of it is."""
    s = make_session(lights=(0,))
    a = np.full((s.height, s.width, 3), 0.5, np.float32)
    a[0, :2] = -0.8                                     # 2 of 512 pixels
    s.maps("results").write(albedo=a)
    assert float(np.nanmin(Session.open(s.root).maps("results").albedo)) == pytest.approx(-0.8)
    a[:2] = -0.8                                        # 64 of 512
    s.maps("results").write(albedo=a)
    with pytest.raises(InvalidSession, match=r"albedo down to -0\.8 in 12\.5 % of its values"):
        _ = Session.open(s.root).maps("results").albedo
