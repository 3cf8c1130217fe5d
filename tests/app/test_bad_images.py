"""fuzz5: image contents broken class by class, opened in the window: one message naming the file, no exception
in a slot, and the window keeps the session it could open (or the one it had)."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
import OpenImageIO as oiio
import pytest

from core.session import Session
from core.sim import simulate_session
from tests.app.test_bad_sessions import TIMEOUT, messages
from tests.app.test_workflow import open_wait

FILES = {"range": "range.exr", "texture": "textures/light_02.exr", "albedo": "results/albedo.exr",
         "specular": "results/specular.exr", "roughness": "results/roughness.exr",
         "status": "results/specular_status.png"}


@pytest.fixture(scope="module")
def estimated(tmp_path_factory: Any) -> Path:
    """A 64 x 32 duck with two textures and its results (built once; tests copy it)."""
    from core.estimation import estimate_job
    from core.progress import run
    folder = tmp_path_factory.mktemp("badimg") / "duck"
    simulate_session(folder, "duck", size=(64, 32), lights=[2, 27], interreflection=False)
    run(estimate_job(Session.open(folder), "conventional"))
    return folder


def read(path: Path) -> tuple[np.ndarray, list[str]]:
    inp = oiio.ImageInput.open(str(path))
    data, names = inp.read_image(oiio.FLOAT), list(inp.spec().channelnames)
    inp.close()
    return data.reshape(data.shape[0], data.shape[1], -1), names


def write(path: Path, data: np.ndarray, names: list[str] | None, kind: Any = oiio.FLOAT, **attrs: Any) -> None:
    spec = oiio.ImageSpec(data.shape[1], data.shape[0], data.shape[2], kind)
    if names:
        spec.channelnames = tuple(names)
    for k, v in attrs.items():
        setattr(spec, k, v)
    tmp = path.with_name("tmp" + path.suffix)
    if attrs.get("deep"):
        assert oiio.ImageBuf(spec).write(str(tmp))
    else:
        out = oiio.ImageOutput.create(str(tmp))
        assert out.open(str(tmp), spec) and out.write_image(np.ascontiguousarray(data))
        out.close()
    tmp.replace(path)


def multipart(path: Path) -> None:
    data, names = read(path)
    specs = []
    for part in ("one", "two"):
        spec = oiio.ImageSpec(data.shape[1], data.shape[0], data.shape[2], oiio.FLOAT)
        spec.channelnames = tuple(names)
        spec.attribute("name", part)
        specs.append(spec)
    tmp = path.with_name("tmp.exr")
    out = oiio.ImageOutput.create(str(tmp))
    assert out.open(str(tmp), specs) and out.write_image(np.ascontiguousarray(data))
    assert out.open(str(tmp), specs[1], "AppendSubimage") and out.write_image(np.ascontiguousarray(data))
    out.close()
    tmp.replace(path)


def _set(data: np.ndarray, where: Any, value: float) -> np.ndarray:
    data[where] = value
    return data


#: kind -> (pixels, names) -> (pixels, names, pixel type, spec attributes) of the file rewritten
REWRITES: dict[str, Any] = {
    "1x1": lambda d, n, png: (d[:1, :1], n, oiio.UINT8 if png else oiio.FLOAT, {}),
    "negated": lambda d, n, png: (-np.abs(d), n, oiio.FLOAT, {}),
    "infinite": lambda d, n, png: (_set(d, np.isfinite(d) if np.isfinite(d).any() else ..., np.inf), n,
                                   oiio.FLOAT, {}),            # the duck has no Ks: all of it then
    "three channels": lambda d, n, png: (np.repeat((d * 255).astype(np.uint8), 3, axis=2), None, oiio.UINT8, {}),
    "codes beyond 4": lambda d, n, png: (np.full(d.shape, 9, np.uint8), None, oiio.UINT8, {}),
    "in percent": lambda d, n, png: (d * 100, n, oiio.FLOAT, {}),
    "one channel NaN": lambda d, n, png: (_set(d, (..., 1), np.nan), n, oiio.FLOAT, {}),
    "1e30": lambda d, n, png: (_set(d, np.isfinite(d), 1e30), n, oiio.FLOAT, {}),
    "shifted window": lambda d, n, png: (d, n, oiio.FLOAT, {"x": 3, "y": 2}),
    "deep": lambda d, n, png: (d, n, oiio.FLOAT, {"deep": True}),
}


def corrupt(path: Path, kind: str) -> None:
    if kind == "zero bytes":
        path.write_bytes(b"")
    elif kind == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    elif kind == "multi-part":
        multipart(path)
    else:
        data, names, pixel, attrs = REWRITES[kind](*read(path), path.suffix == ".png")
        write(path, data, names, pixel, **attrs)


CASES = [(w, k) for w in ("range", "texture", "albedo", "specular", "roughness")
         for k in ("zero bytes", "truncated", "multi-part", "deep", "1x1", "infinite")]
CASES += [("texture", "negated"), ("albedo", "negated"), ("status", "zero bytes"), ("status", "1x1"),
          ("status", "three channels"), ("status", "codes beyond 4"), ("albedo", "in percent"),
          ("albedo", "one channel NaN"), ("texture", "1e30"), ("range", "shifted window"),
          ("texture", "shifted window"), ("albedo", "shifted window")]


@pytest.mark.parametrize("which, kind", CASES)
def test_a_broken_image_is_one_message_naming_it(qtbot: Any, make_window: Any, estimated: Path, tmp_path: Path,
                                                 which: str, kind: str) -> None:
    folder = Path(shutil.copytree(estimated, tmp_path / "s"))
    culprit = folder / FILES[which]
    corrupt(culprit, kind)
    before = culprit.read_bytes()
    win = make_window(None, None)
    opened = open_wait(qtbot, win, folder)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    qtbot.wait(300)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    said = messages(win)
    assert len(said) == 1 and said[0].startswith(f"{culprit}: ") and "\n" not in said[0], said
    assert not opened or win.rig.session.root == folder      # opened: the headers read; a map is read when used
    assert culprit.read_bytes() == before
