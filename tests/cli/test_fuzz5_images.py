"""fuzz5: image contents (the range, a texture, the result maps) broken class by class; each is refused by info,
render, export and estimate in one line naming the file, exit 2, and nothing of the user's is written over."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from tests.cli.test_bad_input import one_line_error

FILES = {"range": "range.exr", "texture": "textures/light_00.exr", "albedo": "results/albedo.exr",
         "specular": "results/specular.exr", "roughness": "results/roughness.exr"}


def read(path: Path) -> tuple[np.ndarray, list[str]]:
    inp = oiio.ImageInput.open(str(path))
    data, names = inp.read_image(oiio.FLOAT), list(inp.spec().channelnames)
    inp.close()
    return data, names


def spec_of(data: np.ndarray, names: list[str], part: str = "") -> oiio.ImageSpec:
    spec = oiio.ImageSpec(data.shape[1], data.shape[0], data.shape[2], oiio.FLOAT)
    spec.channelnames = tuple(names)
    if part:
        spec.attribute("name", part)
    return spec


def write_multipart(path: Path) -> None:
    data, names = read(path)
    tmp = path.with_name("tmp.exr")
    out = oiio.ImageOutput.create(str(tmp))
    assert out.open(str(tmp), [spec_of(data, names, "one"), spec_of(data, names, "two")])
    assert out.write_image(np.ascontiguousarray(data))
    assert out.open(str(tmp), spec_of(data, names, "two"), "AppendSubimage")
    assert out.write_image(np.ascontiguousarray(data))
    out.close()
    tmp.replace(path)


def write_deep(path: Path) -> None:
    data, names = read(path)
    spec = spec_of(data, names)
    spec.deep = True
    tmp = path.with_name("tmp.exr")
    assert oiio.ImageBuf(spec).write(str(tmp))
    tmp.replace(path)


COMMANDS = {"info": [], "render": ["--light", "0,0,200", "--size", "16x16", "--out", "OUT/r.png"],
            "export": ["--format", "obj", "--out", "OUT/m.obj"], "estimate": ["--method", "conventional"]}


def refused_everywhere(session: Path, tmp_path: Path, cli, culprit: Path, says: str, commands=COMMANDS) -> None:
    """Every command ends in one line naming ``culprit`` and ``says``; the results and the file stay as they are."""
    before = {p: p.read_bytes() for p in session.rglob("*") if p.is_file()}
    out = tmp_path / "out"
    out.mkdir(exist_ok=True)
    for command in commands:
        if command == "estimate" and culprit.parent.name == "results":
            continue            # estimate writes a new results folder: the maps are not its input
        argv = [command, str(session)] + [a.replace("OUT", str(out)) for a in COMMANDS[command]]
        code, _, err = cli(argv)
        one_line_error(code, err, str(culprit), says, command=command)
    assert not any(out.iterdir())
    assert {p: p.read_bytes() for p in session.rglob("*") if p.is_file()} == before


@pytest.mark.parametrize("which", sorted(FILES))
@pytest.mark.parametrize("make, says", [
    (write_multipart, "more than one image"),   # read its first part only: another tool may read another
    (write_deep, "deep image"),                 # said "some pixels have NaN in only some of X, Y, Z" (or passed)
])
def test_a_multi_part_or_deep_exr_is_refused_naming_it(session_copy, tmp_path, cli, which, make, says):
    culprit = session_copy / FILES[which]
    make(culprit)
    refused_everywhere(session_copy, tmp_path, cli, culprit, says)


def write(path: Path, data: np.ndarray, names: list[str]) -> None:
    tmp = path.with_name("tmp.exr")
    out = oiio.ImageOutput.create(str(tmp))
    assert out.open(str(tmp), spec_of(data, names)) and out.write_image(np.ascontiguousarray(data))
    out.close()
    tmp.replace(path)


def test_a_negated_texture_is_refused_naming_it(session_copy, tmp_path, cli):
    """A texture with every value negated (each above -0.25 x full scale) was estimated, exit 0, into an albedo
    map that info, render and export then refused, naming the albedo map and not the texture."""
    tex = session_copy / FILES["texture"]
    data, names = read(tex)
    write(tex, -np.abs(data), names)
    readers = {c: a for c, a in COMMANDS.items() if c != "export"}    # export reads the maps, not the textures
    refused_everywhere(session_copy, tmp_path, cli, tex, "negative radiance", readers)


@pytest.mark.parametrize("everywhere", [True, False])
def test_a_texture_of_1e30_is_refused_naming_it(session_copy, tmp_path, cli, everywhere):
    """1e30 in a texture (everywhere, or at one pixel) was read as saturated: the light was silently left out of
    the estimate, exit 0."""
    tex = session_copy / FILES["texture"]
    data, names = read(tex)
    finite = np.isfinite(data)
    if not everywhere:
        finite &= np.cumsum(finite.ravel()).reshape(finite.shape) == 1
    data[finite] = 1e30
    write(tex, data, names)
    readers = {c: a for c, a in COMMANDS.items() if c != "export"}
    refused_everywhere(session_copy, tmp_path, cli, tex, "full scale", readers)


@pytest.mark.parametrize("which", sorted(FILES))
@pytest.mark.parametrize("window", ["shifted", "cropped"])
def test_an_exr_whose_data_window_is_not_the_image_is_refused(session_copy, tmp_path, cli, which, window):
    """A data window at (3, 2), or inside a larger display window, was read as the image from (0, 0): its pixels
    shifted against the range's, exit 0 (other tools place them by the windows)."""
    culprit = session_copy / FILES[which]
    data, names = read(culprit)
    spec = spec_of(data, names)
    if window == "shifted":
        spec.x, spec.y = 3, 2
    else:
        spec.full_width, spec.full_height = data.shape[1] + 10, data.shape[0] + 4
    tmp = culprit.with_name("tmp.exr")
    out = oiio.ImageOutput.create(str(tmp))
    assert out.open(str(tmp), spec) and out.write_image(np.ascontiguousarray(data))
    out.close()
    tmp.replace(culprit)
    refused_everywhere(session_copy, tmp_path, cli, culprit, "data window")


def _one_channel_nan(data, names):
    data = data.copy()
    data[..., 1] = np.nan
    return data, names


def _times(k):
    return lambda data, names: (data * k, names)


@pytest.mark.parametrize("which, make, says", [
    ("albedo", _one_channel_nan, "NaN in only some channels"),     # said "holds no estimated pixel"
    ("specular", lambda d, n: (np.where(np.isnan(d), 0.5, d).astype(np.float32), n), None),   # a good case
    ("albedo", _times(100.0), "a fraction, not percent"),           # albedo in percent: rendered, exit 0
    ("roughness", _times(180 / np.pi), "radians, not degrees"),     # sigma in degrees: rendered, exit 0
    ("roughness", lambda d, n: (np.full_like(d, 1e30), n), "radians, not degrees"),
    ("specular", lambda d, n: (np.full_like(d, 1e30), n), "above 1e+06"),
])
def test_a_map_in_other_units_or_with_partial_nan_is_refused(session_copy, tmp_path, cli, which, make, says):
    culprit = session_copy / FILES[which]
    write(culprit, *make(*read(culprit)))
    if says is None:
        assert cli(["info", str(session_copy)]).code == 0
        return
    readers = {c: a for c, a in COMMANDS.items() if c != "estimate"}
    refused_everywhere(session_copy, tmp_path, cli, culprit, says, readers)


def _one_pixel(value):
    def make(data, names):
        data = data.copy()
        h, w = np.argwhere(np.isfinite(data).all(-1))[len(np.argwhere(np.isfinite(data).all(-1))) // 2]
        data[h, w] = value
        return data, names
    return make


@pytest.mark.parametrize("which, make, says", [
    ("albedo", _one_pixel(1e30), "a damaged value"),          # every light's residual was 1e30, render and export ran
    ("albedo", _one_pixel(-1e30), "a damaged value"),
    ("specular", lambda d, n: _one_pixel(1e30)(np.where(np.isnan(d), 0.1, d).astype(np.float32), n),
     "a damaged value"),
    ("albedo", lambda d, n: (np.full_like(d, np.nan), n), "no estimated pixel"),   # info said the session was fine
])
def test_one_damaged_pixel_or_an_albedo_of_nan_is_refused_by_every_reader(session_copy, tmp_path, cli, which, make,
                                                                          says):
    culprit = session_copy / FILES[which]
    write(culprit, *make(*read(culprit)))
    readers = {c: a for c, a in COMMANDS.items() if c != "estimate"}
    refused_everywhere(session_copy, tmp_path, cli, culprit, says, readers)


def test_an_odd_estimated_pixel_does_not_refuse_the_map(session_copy, cli):
    """One albedo of 20 (beyond 10 but in one pixel: an estimate's odd pixel) and one of -0.8 still read."""
    culprit = session_copy / FILES["albedo"]
    data, names = read(culprit)
    px = np.argwhere(np.isfinite(data).all(-1))
    data[tuple(px[3])], data[tuple(px[-3])] = 20.0, -0.8
    write(culprit, data, names)
    assert cli(["info", str(session_copy)]).code == 0


def _rewrite(fn):
    """A corruption that rewrites the image's float pixels and names: ``fn(data, names) -> (data, names)``."""
    def make(path: Path) -> None:
        write(path, *fn(*read(path)))
    return make


def _png_renamed(path: Path) -> None:
    data, _ = read(path)
    tmp = path.with_name("tmp.png")
    out = oiio.ImageOutput.create(str(tmp))
    u8 = np.ascontiguousarray((np.nan_to_num(data).clip(0, 1) * 255).astype(np.uint8))
    assert out.open(str(tmp), oiio.ImageSpec(data.shape[1], data.shape[0], data.shape[2], oiio.UINT8))
    assert out.write_image(u8)
    out.close()
    tmp.replace(path)


def _uint32(path: Path) -> None:
    data, names = read(path)
    spec = oiio.ImageSpec(data.shape[1], data.shape[0], data.shape[2], oiio.UINT32)
    spec.channelnames = tuple(names)
    tmp = path.with_name("tmp.exr")
    out = oiio.ImageOutput.create(str(tmp))
    assert out.open(str(tmp), spec) and out.write_image(np.ascontiguousarray(np.nan_to_num(data).astype(np.uint32)))
    out.close()
    tmp.replace(path)


def _infinite(data, names):
    data = data.copy()
    data[np.isfinite(data)] = np.inf
    return data, names


#: (corruption, what the line says); each was already refused by info and estimate (the Hypothesis fuzz of
#: test_fuzz.py), these check render and export too, for every image the session format names
CLASSES = {
    "zero bytes": (lambda p: p.write_bytes(b""), "not a readable image"),
    "truncated": (lambda p: p.write_bytes(p.read_bytes()[:60]), "not a readable image"),
    "png renamed .exr": (_png_renamed, "is a png file named .exr"),
    "one channel": (_rewrite(lambda d, n: (d[..., :1], ["Q"])), "has channels Q, expected"),
    "other names": (_rewrite(lambda d, n: (d, [f"c{i}" for i in range(len(n))])), "missing"),
    "uint32 pixels": (_uint32, "expected float"),
    "another size": (_rewrite(lambda d, n: (d[:-2], n)), "is 32x14 pixels"),
    "1x1": (_rewrite(lambda d, n: (d[:1, :1], n)), "is 1x1 pixels"),
    "1xN": (_rewrite(lambda d, n: (d[:1], n)), "is 32x1 pixels"),
    "infinite": (_rewrite(_infinite), "infinite"),
}


@pytest.mark.parametrize("which", sorted(FILES))
@pytest.mark.parametrize("kind", sorted(CLASSES))
def test_a_broken_image_is_refused_by_every_command_naming_it(session_copy, tmp_path, cli, which, kind):
    culprit = session_copy / FILES[which]
    make, says = CLASSES[kind]
    make(culprit)
    lazily = kind == "infinite" and which == "texture"    # pixels, read by what uses them: export does not
    readers = {c: a for c, a in COMMANDS.items() if not (lazily and c == "export")}
    refused_everywhere(session_copy, tmp_path, cli, culprit, says, readers)


@pytest.mark.parametrize("values, says", [(np.nan, "no valid range pixel"), (-1.0, "camera")])
def test_an_all_nan_or_negated_range_is_refused_by_every_command(session_copy, tmp_path, cli, values, says):
    rng = session_copy / FILES["range"]
    data, names = read(rng)
    write(rng, np.full_like(data, np.nan) if np.isnan(values) else data * values, names)
    refused_everywhere(session_copy, tmp_path, cli, rng, says)


def test_a_cut_header_is_said_once_per_reason(session_copy, cli):
    """OpenImageIO says a cut EXR header's first reason twice ('End of file attempting to read header', then 'Unable
    to extract header byte'): the line gave each of its lines, the same twice; now each once."""
    texture = session_copy / "textures" / "light_00.exr"
    texture.write_bytes(texture.read_bytes()[:200])
    code, _, err = cli(["info", str(session_copy)])
    one_line_error(code, err, str(texture), "not a readable image", command="info")
    assert err.count("attempting to read header") == 1 and "Unable to extract header byte" in err, err
