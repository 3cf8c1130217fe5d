"""Property-based fuzzing (issue 13): mutated manifests, images and arguments, and interruptions.

Every run must end in exit 0, or exit 2 with one line naming the file or the
option, never a traceback (an unexpected exception fails the test in-process),
never a write outside the session and never the loss of a file the user made.
Commands run in-process through :func:`reflectscan.cli.main` for speed; a few
run as subprocesses end to end.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reflectscan.cli import main

pytestmark = pytest.mark.slow

PROGRESS = re.compile(r"^[^:]+: \d+/\d+ \(\d+%\)$")
FUZZ = settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
                database=None)
USER_FILE = "my_notes.txt"


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    """A 16x8 simulated sphere with three textures, a selection, results and a cache (built once)."""
    out = tmp_path_factory.mktemp("fuzzbase") / "session"
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        assert main(["simulate", "sphere", "--out", str(out), "--size", "16x8", "--lights", "2,3,44"]) == 0
        assert main(["estimate", str(out)]) == 0        # results/ and cache/formfactors.npz
    (out / "selection.json").write_text(json.dumps({"lights": [2, 3, 44], "normal_window": 5}))
    (out / USER_FILE).write_text("the user's own notes")
    return out


class Sandbox:
    """A fresh copy of the base session inside a folder that also holds a file of the user."""

    def __init__(self, base: Path, where: Path):
        if where.exists():
            shutil.rmtree(where)
        where.mkdir(parents=True)
        self.top = where
        self.root = where / "session"
        shutil.copytree(base, self.root)
        (where / "outside.txt").write_text("outside")
        self.before_outside = self.listing_outside()

    def listing_outside(self) -> list[str]:
        return sorted(str(p.relative_to(self.top)) for p in self.top.rglob("*")
                      if not p.is_relative_to(self.root))

    def check(self) -> None:
        assert self.listing_outside() == self.before_outside, "something was written outside the session"
        assert (self.top / "outside.txt").read_text() == "outside"
        assert (self.root / USER_FILE).read_text() == "the user's own notes", "a user file was lost"


def check_outcome(code: int, err: str, names: list[str]) -> None:
    """Exit 0, or exit 2 with a single error line naming one of ``names``."""
    assert "Traceback" not in err, err
    if code == 0:
        return
    assert code == 2, f"exit {code}: {err}"
    lines = [ln for ln in err.strip().splitlines() if not PROGRESS.match(ln.strip("\r"))
             and not ln.startswith("note: ")]
    assert len(lines) == 1, f"expected one error line, got {err!r}"
    assert ": error: " in lines[0], lines[0]
    assert any(n in lines[0] for n in names), f"none of {names} named in {lines[0]!r}"


# ------------------------------------------------------------------ manifests
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-10**30, 10**30) | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=12) | st.sampled_from(["../x.exr", "/etc/passwd", "range.exr", "textures/light_02.exr",
                                               "a\u0000b", "textures/../range.exr", ""]),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6), kids, max_size=4),
    max_leaves=8)


def json_paths(obj, prefix=()):
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from json_paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj[:3]):
            yield from json_paths(v, prefix + (i,))


@st.composite
def manifest_mutation(draw, manifest: dict):
    paths = [p for p in json_paths(manifest) if p]
    kind = draw(st.sampled_from(["set", "delete", "text"]))
    if kind == "text":
        return ("text", draw(st.sampled_from(["truncate", "nan", "infinity", "deep", "dupkey", "bytes"])),
                draw(st.integers(0, 10**6)))
    return (kind, draw(st.sampled_from(paths)), draw(JSON_VALUES) if kind == "set" else None)


def apply_manifest_mutation(root: Path, mutation) -> None:
    p = root / "session.json"
    kind, what, value = mutation
    if kind == "text":
        text = p.read_text(encoding="utf-8")
        if what == "truncate":
            text = text[: value % max(1, len(text))]
        elif what == "nan":
            text = text.replace('"light_intensity": 250000.0', '"light_intensity": NaN')
        elif what == "infinity":
            text = text.replace('"width": 16', '"width": Infinity')
        elif what == "deep":
            text = text[:-2] + ', "z": ' + "[" * (1000 + value % 100000) + "]" * (1000 + value % 100000) + "}"
        elif what == "dupkey":
            text = text.replace('"height": 8', '"height": 8, "height": 9')
        else:
            data = bytearray(text.encode())
            data[value % len(data)] ^= 0xFF
            p.write_bytes(bytes(data))
            return
        p.write_text(text, encoding="utf-8")
        return
    m = json.loads(p.read_text(encoding="utf-8"))
    d = m
    for k in what[:-1]:
        d = d[k]
    if kind == "delete":
        del d[what[-1]]
    else:
        d[what[-1]] = value
    p.write_text(json.dumps(m), encoding="utf-8")


@settings(FUZZ, max_examples=1500)
@given(data=st.data())
def test_fuzzed_manifests_are_read_or_refused_in_one_line(base, tmp_path, data, cli):
    manifest = json.loads((base / "session.json").read_text())
    mutation = data.draw(manifest_mutation(manifest))
    box = Sandbox(base, tmp_path / "box")
    apply_manifest_mutation(box.root, mutation)
    command = data.draw(st.sampled_from(["info", "info", "info", "select", "estimate"]))
    argv = [command, str(box.root)] + (["--method", "conventional", "--results", "fz"] if command == "estimate" else [])
    code, _, err = cli(argv)
    check_outcome(code, err, [str(box.root)])
    box.check()


# ------------------------------------------------------------------ images
IMAGE_FILES = ["range.exr", "textures/light_02.exr", "textures/light_44.exr", "results/albedo.exr",
               "cache/formfactors.npz", "selection.json"]


def _write_image(path: Path, data: np.ndarray, fmt=oiio.FLOAT, channels=None, suffix_format: str | None = None):
    h, w, c = data.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    if channels:
        spec.channelnames = channels
    tmp = path.with_name("fuzz-tmp." + (suffix_format or path.suffix.lstrip(".")))
    out = oiio.ImageOutput.create(str(tmp))
    assert out.open(str(tmp), spec) and out.write_image(np.ascontiguousarray(data))
    out.close()
    tmp.replace(path)


@settings(FUZZ, max_examples=1000)
@given(file=st.sampled_from(IMAGE_FILES),
       kind=st.sampled_from(["truncate", "flip", "empty", "values", "shape", "uint8", "tiff", "fifo", "folder"]),
       pos=st.integers(0, 10**6), value=st.sampled_from([np.nan, np.inf, -np.inf, -1e3, 1e30, 0.0, -0.1]),
       command=st.sampled_from(["info", "estimate", "residuals", "select"]))
def test_fuzzed_images_are_read_or_refused_in_one_line(base, tmp_path, file, kind, pos, value, command, cli):
    box = Sandbox(base, tmp_path / "box")
    p = box.root / file
    if kind == "truncate":
        data = p.read_bytes()
        p.write_bytes(data[: pos % len(data)])
    elif kind == "flip":
        data = bytearray(p.read_bytes())
        for k in range(1 + pos % 5):
            data[(pos * (k + 7)) % len(data)] ^= 0xA5
        p.write_bytes(bytes(data))
    elif kind == "empty":
        p.write_bytes(b"")
    elif kind == "fifo":
        p.unlink()
        os.mkfifo(p)
    elif kind == "folder":
        p.unlink()
        p.mkdir()
    elif p.suffix == ".exr":
        inp = oiio.ImageInput.open(str(p))
        img, names = inp.read_image(oiio.FLOAT), inp.spec().channelnames
        inp.close()
        if kind == "values":
            flat = img.reshape(-1, img.shape[-1])
            flat[pos % flat.shape[0]] = value
            _write_image(p, img, channels=names)
        elif kind == "shape":
            _write_image(p, img[: 1 + pos % img.shape[0], : 1 + pos % img.shape[1]], channels=names)
        elif kind == "uint8":
            _write_image(p, np.nan_to_num(img).clip(0, 1).astype(np.uint8), oiio.UINT8, names)
        else:
            _write_image(p, img, channels=names, suffix_format="tif")
    argv = [command, str(box.root)] + (["--method", "conventional", "--results", "fz"] if command == "estimate" else [])
    code, _, err = cli(argv)
    check_outcome(code, err, [str(box.root)])
    box.check()


# ------------------------------------------------------------------ arguments
WEIRD = st.sampled_from(["nan", "inf", "-inf", "-1", "0", "1e309", "", " ", "x",
                         "\u00e9\u00e8", "10**30", "99999999999",
                         "../x", "../../escape", "/tmp/abs-fuzz", "a\u0000b", "1,99", "0,0,0", "0,0,200", "-5,0,0",
                         "results", "ground_truth", ".", "..", "1x1", "16x8", "0x0", "99999x2", "auto", "all", "none",
                         "7", "3", "20", "-0", "1e-300", "x" * 300])
COMMANDS = {
    "info": [],
    "select": ["--th1", "--th2", "--tr", "--tr-diffuse", "--normal-window"],
    "estimate": ["--method", "--results", "--combine", "--th1", "--th2", "--fit-below", "--normal-window"],
    "render": ["--light", "--view", "--size", "--results", "--exposure", "--out"],
    "compare": ["--out", "--scale"],
    "residuals": ["--results", "--angle-samples"],
    "export": ["--format", "--results", "--out"],
}
POSITIONAL = {"compare": ["results", "ground_truth"]}
REQUIRED = {"render": {"--light": "0,0,200", "--out": "r.png"}, "export": {"--format": "obj", "--out": "m.obj"}}


@settings(FUZZ, max_examples=1000)
@given(data=st.data())
def test_fuzzed_arguments_run_or_are_refused_in_one_line(base, tmp_path, data, monkeypatch, cli):
    box = Sandbox(base, tmp_path / "box")
    monkeypatch.chdir(box.root)        # relative --out paths land in the session (checked by the sandbox)
    command = data.draw(st.sampled_from(sorted(COMMANDS)))
    opts = dict(REQUIRED.get(command, {}))
    options = COMMANDS[command]
    chosen = data.draw(st.lists(st.sampled_from(options), max_size=3, unique=True)) if options else []
    for opt in chosen:
        opts[opt] = data.draw(WEIRD)
    if "--out" in opts and command != "compare":   # the outside of the session is the user's: keep it there
        opts["--out"] = str(box.root / "o" / Path(opts["--out"].replace("\x00", "_").replace("..", "_")).name) + \
            {"render": ".png", "export": ".obj"}[command] if opts["--out"].strip(". /") else opts["--out"]
    argv = [command, str(box.root), *POSITIONAL.get(command, [])]
    for k, v in opts.items():
        argv.append(f"{k}={v}")
    code, _, err = cli(argv)
    check_outcome(code, err, [str(box.root), *opts, "argument"])
    box.check()


@pytest.mark.parametrize("argv", [
    ["simulate", "sphere", "--size", "16x8", "--noise", "nan"],
    ["simulate", "sphere", "--size", "16x4", "--seed=-1"],
    ["info", "a\x01b"],
    ["scan", "--scanner", "sim:sphere", "--size", "16x8", "--lights", "1,99"],
    ["render", "DIR", "--light", "0,0,200", "--exposure", "0", "--out", "x.png"],
])
def test_no_traceback_end_to_end(tmp_path, argv, cli_process):
    argv = [str(tmp_path / "s") if a == "DIR" else a for a in argv]
    if argv[0] in ("simulate", "scan"):
        argv += ["--out", str(tmp_path / "s")]
    r = cli_process(*argv, cwd=tmp_path)
    check_outcome(r.code, r.err, ["--", str(tmp_path), "a\x01b", "a\\x01b"])  # control characters escaped
    assert r.code == 2
    assert not (tmp_path / "s").exists() or argv[0] == "info"


# ------------------------------------------------------------------ interruptions
@settings(max_examples=6, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(delay=st.floats(0.2, 4.0), sig=st.sampled_from([signal.SIGINT, signal.SIGKILL]))
def test_an_interrupted_scan_leaves_a_valid_folder_and_resume_completes(tmp_path, delay, sig, cli_process,
                                                                       reflectscan_command):
    out = tmp_path / f"scan-{time.monotonic_ns()}"
    args = ["scan", "--scanner", "sim:sphere", "--size", "16x8", "--lights", "1,2,3,44",
            "--column-period", "0.02", "--out", str(out)]
    p = subprocess.Popen([*reflectscan_command, *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert "Traceback" not in err, err
    if sig == signal.SIGINT and p.returncode != 0:
        assert p.returncode == 130, err
    code, _, ierr = cli_process("info", str(out))
    assert "Traceback" not in ierr
    refused = r"range image is missing|manifest is missing|is not a folder|does not exist"
    assert code == 0 or re.search(refused, ierr), ierr
    r = cli_process(*args, "--resume", timeout=300)
    assert r.code == 0, r.err
    code, _, ierr = cli_process("info", str(out))
    assert code == 0, ierr
    from core.session import Session
    assert Session.open(out).lights == [1, 2, 3, 44]


@settings(max_examples=3, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(delay=st.floats(0.3, 3.0), sig=st.sampled_from([signal.SIGINT, signal.SIGKILL]))
def test_an_interrupted_estimate_keeps_the_old_results_or_the_new(base, tmp_path, delay, sig, cli_process,
                                                                   reflectscan_command):
    box = Sandbox(base, tmp_path / f"box-{time.monotonic_ns()}")
    old = (box.root / "results" / "albedo.exr").read_bytes()
    p = subprocess.Popen([*reflectscan_command, "estimate", str(box.root)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert "Traceback" not in err, err
    assert cli_process("info", str(box.root)).code == 0
    albedo = box.root / "results" / "albedo.exr"
    assert albedo.is_file() and (albedo.read_bytes() == old or (box.root / "results" / "estimation.json").is_file())
    r = cli_process("estimate", str(box.root), "--method", "conventional", timeout=300)
    assert r.code == 0, r.err
    assert not [q.name for q in box.root.iterdir() if q.name.startswith((".tmp-", ".old-"))]
    box.check()
