"""The commands that read results check what they rest on (``estimation.json``'s ``inputs``): maps copied from
another session of the same size are refused with one line (exit 2), stale maps are used with one warning line,
``info`` says which, and results without a record are read as before."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from core.session import Session

SIZE = (64, 32)


def commands(folder: Path, out: Path) -> dict[str, list[str]]:
    """Every command that uses the maps of ``folder/results``, writing under ``out``."""
    return {"export": ["export", str(folder), "--format", "ply", "--out", str(out / "m.ply")],
            "render": ["render", str(folder), "--light", "0,0,200", "--size", "64x64", "--out", str(out / "r.png")],
            "residuals": ["residuals", str(folder), "--no-interreflection", "--angle-samples", "2"],
            "compare": ["compare", str(folder), "results", "ground_truth", "--out", "cmp"]}


@pytest.mark.parametrize("command", ["export", "render", "residuals", "compare"])
def test_maps_copied_from_another_session_are_refused_in_one_line(cli: Callable, prov_copied: Path, tmp_path: Path,
                                                                  command: str) -> None:
    before = sorted(p.name for p in (prov_copied / "results").iterdir())
    r = cli(commands(prov_copied, tmp_path)[command])
    assert r.code == 2 and r.out == "", r
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.err
    assert lines[0].startswith(f"reflectscan {command}: error: {prov_copied / 'results' / 'estimation.json'}: ")
    assert "range.exr differs" in lines[0] and f"estimate again ('reflectscan estimate {prov_copied}')" in lines[0]
    assert sorted(p.name for p in (prov_copied / "results").iterdir()) == before       # nothing written
    assert not list(tmp_path.glob("m*.ply")) and not (tmp_path / "r.png").exists()


def test_info_reports_maps_of_other_geometry_and_exits_0(cli: Callable, prov_copied: Path) -> None:
    r = cli(["info", str(prov_copied)])
    assert r.code == 0, r
    line = next(ln for ln in r.out.splitlines() if ln.startswith("inputs"))
    assert line.startswith("inputs    results: these maps are of other geometry: range.exr differs")
    assert "ground_truth" not in "".join(ln for ln in r.out.splitlines() if ln.startswith("inputs"))


@pytest.mark.parametrize("command", ["export", "render", "residuals", "compare"])
def test_stale_maps_are_used_with_one_warning_line(cli: Callable, prov_duck: Path, tmp_path: Path,
                                                   command: str) -> None:
    s = Session.open(prov_duck)
    s.add_texture(27, s.texture(27) * np.float32(1.02))      # light 27 re-captured since the estimation
    r = cli(commands(prov_duck, tmp_path)[command])
    assert r.code == 0, r
    warnings = [ln for ln in r.err.splitlines() if "warning:" in ln]
    assert warnings == [f"reflectscan {command}: warning: {prov_duck / 'results' / 'estimation.json'}: these maps are "
                        f"stale: light 27 re-captured since they were estimated; they still fit the geometry; to use "
                        f"the textures as they are now, estimate again ('reflectscan estimate {prov_duck}')"], r.err


def test_info_says_current_stale_or_not_checked(cli: Callable, prov_duck: Path) -> None:
    def inputs() -> list[str]:
        r = cli(["info", str(prov_duck)])
        assert r.code == 0, r
        return [ln for ln in r.out.splitlines() if ln.startswith("inputs")]

    assert inputs() == ["inputs    results: current (the range, rig and textures they were estimated from)"]
    s = Session.open(prov_duck)
    s.add_texture(40, s.texture(2))
    assert inputs() == [f"inputs    results: these maps are stale: light 40 captured since they were estimated; "
                        f"they still fit the geometry; to use the textures as they are now, estimate again "
                        f"('reflectscan estimate {prov_duck}')"]
    p = prov_duck / "results" / "estimation.json"
    p.write_text(json.dumps({k: v for k, v in json.loads(p.read_text()).items() if k != "inputs"}))
    assert inputs() == ["inputs    results: not checked (it records no inputs: an older version or another tool "
                        "made these maps)"]


def test_results_of_an_older_version_are_read_as_before(cli: Callable, prov_copied: Path, tmp_path: Path) -> None:
    """An estimation.json without ``inputs`` (our older versions, another lab's tool): nothing is checked."""
    p = prov_copied / "results" / "estimation.json"
    p.write_text(json.dumps({k: v for k, v in json.loads(p.read_text()).items() if k != "inputs"}))
    for argv in commands(prov_copied, tmp_path).values():
        r = cli(argv)
        assert r.code == 0 and "warning" not in r.err, r
