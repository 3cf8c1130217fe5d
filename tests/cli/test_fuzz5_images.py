"""fuzz5: image contents (the range, a texture, the result maps) broken class by class; each is refused by info,
render, export and estimate in one line naming the file, exit 2, and nothing of the user's is written over."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from reflectscan.cli import main
from tests.cli.test_bad_input import one_line_error

FILES = {"range": "range.exr", "texture": "textures/light_00.exr", "albedo": "results/albedo.exr",
         "specular": "results/specular.exr", "roughness": "results/roughness.exr"}


@pytest.fixture(scope="module")
def estimated_once(tmp_path_factory):
    """A small simulated sphere with its results (built once; tests copy it)."""
    out = tmp_path_factory.mktemp("fuzz5img") / "sphere"
    assert main(["simulate", "sphere", "--out", str(out), "--size", "32x16", "--lights", "0,5,20,33,40"]) == 0
    assert main(["estimate", str(out)]) == 0
    return out


@pytest.fixture
def session_copy(estimated_once, tmp_path) -> Path:
    return Path(shutil.copytree(estimated_once, tmp_path / "sphere", symlinks=True))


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
