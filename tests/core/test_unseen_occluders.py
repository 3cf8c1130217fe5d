"""Shadows cast by surfaces the scanner never saw (Mitsuba 3 session, tests/data/heldout).

``heldout-cylinder-pipe`` (scripts/reference/variants.py, docs/reference_renderer.md, "Held-out
shapes"): a closed cylinder of 20 mm radius 30 mm behind the axis inside a half-pipe (160 degrees
of 80 mm about the axis, concave side towards it), albedo 0.8, 256 x 96 at 1024 spp.  Rays
through the axis meet the cylinder only on the arc facing the axis; its sides beyond the tangent
points are never scanned, yet they shadow the pipe from the lights beside the camera.  The range
mesh calls those pixels lit (docs/estimation.md, "Shadows the mesh does not cast").
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from core.estimation import estimate_job
from core.estimation.observations import unpredicted_shadows
from core.progress import run
from core.session import Session

DATA = Path(__file__).resolve().parents[1] / "data" / "heldout" / "heldout-cylinder-pipe"


@pytest.fixture(scope="module")
def relative_error(tmp_path_factory) -> np.ndarray:
    """(n,) mean over RGB of |refined / true - 1| at the surface pixels."""
    dst = tmp_path_factory.mktemp("occluders") / DATA.name
    shutil.copytree(DATA, dst)
    s = Session.open(dst)
    e = run(estimate_job(s, "refined"))
    r = np.abs(e.albedo / s.maps("ground_truth").albedo - 1.0)
    ok = np.isfinite(r).all(axis=-1)
    assert ok.sum() > 7000
    return r[ok].mean(axis=-1)


def test_the_pipe_behind_the_cylinder_keeps_its_albedo(relative_error):
    """Measured: 1 of 7686 pixels more than 30 % off, the 99th percentile 5.2 %; before, 320 pixels
    read 0-5 % of the true albedo (the brightest light's observation was in the unseen side's shadow)
    and the 99th percentile was 98.7 %; with the rule per patch alone (no pixel's), 4 pixels."""
    assert (relative_error > 0.3).mean() < 0.002, (relative_error > 0.3).sum()
    assert np.percentile(relative_error, 99) < 0.1
    assert np.median(relative_error) < 0.01


def test_a_dark_observation_is_condemned_only_by_a_comparably_lit_light():
    """Three lights on one patch: two in the unseen shadow (B / H 0.02) and one lit (1.0), all about as
    brightly lit; on a second patch a light grazing it (H 0.05, B / H 3: interreflection and an
    uncertain normal) beside a well-lit one reading 0.5 condemns nothing; on a third, one light
    alone is never condemned."""
    h = np.array([[1.0, 1.0, 1.0], [1.0, 1.0, 0.0], [0.9, 0.05, 0.0]])     # (k lights, P patches)
    c = np.array([[0.02, 0.5, 0.01], [0.02, 0.5, 0.0], [1.0, 3.0, 0.0]])
    usable = np.array([[True, True, True], [True, False, False], [True, True, False]])
    b = (c * h)[..., None] / 3.0 * np.ones(3)                               # grey: B summed over RGB = c H
    out = unpredicted_shadows(b, h, usable)
    np.testing.assert_array_equal(out, [[True, False, False], [True, False, False], [False, False, False]])


def test_the_pixel_inspector_names_the_observations_left_out(tmp_path):
    """On the pipe behind the cylinder (pixel row 41, column 207) lights 0 and 42 read 3-8 % of light
    59's B / H, as brightly lit: the inspector calls them shadowed, with the reason, as the
    estimation left them out; light 59 stays diffuse."""
    from core.estimation.inspect import inspection_job

    dst = tmp_path / DATA.name
    shutil.copytree(DATA, dst)
    s = Session.open(dst)
    run(estimate_job(s, "refined"))
    p = run(inspection_job(Session.open(dst), "results")).pixel(41, 207)
    kind = dict(zip(p.lights.tolist(), p.kinds, strict=True))
    why = dict(zip(p.lights.tolist(), p.reasons, strict=True))
    assert kind[0] == kind[42] == "shadowed" and "never saw" in why[0] and "never saw" in why[42]
    assert kind[59] == "diffuse"
    assert kind[37] == "shadowed" and "blocks" in why[37]          # a shadow the mesh casts


def test_estimate_says_how_many_observations_it_left_out(tmp_path, capsys):
    """The command prints the count and estimation.json holds it; a fold in front of the axis, whose
    every surface is scanned, has none and no such line."""
    import json

    from reflectscan.cli import main

    folds = Path(__file__).resolve().parents[1] / "data" / "reference" / "fold-sheet-front"
    for src, some in ((DATA, True), (folds, False)):
        dst = tmp_path / src.name
        shutil.copytree(src, dst)
        assert main(["estimate", str(dst)]) == 0
        out = capsys.readouterr().out
        n = json.loads((dst / "results" / "estimation.json").read_text())["counts"]["unseen_shadows"]
        lines = [line for line in out.splitlines() if "never saw" in line]
        if some:
            assert n > 500 and lines == [f"left out {n} observation(s) in shadows of surfaces the scan never saw: "
                                         f"far darker than under lights as bright (docs/estimation.md)"]
        else:
            assert n == 0 and not lines
