"""A saturated colour against Mitsuba 3: the red sheet (tests/data/heldout/heldout-sheet-red).

The 90 degree sheet fold of ``scripts/reference/kinds.py``, albedo (0.9, 0.05, 0.05), rendered at
256 x 96, 256 spp (``scripts/render_reference.py heldout-sheet-red --spp 256 --extra-lights ""``;
docs/reference_renderer.md, "Round 16 kinds").  Its red gathers as much as a white sheet's, its
green and blue next to nothing: the rules that read one channel for all three read the wrong one.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from core.estimation import estimate_job
from core.progress import run
from core.session import Session
from core.sim.reference import fold_regions

DATA = Path(__file__).resolve().parents[1] / "data" / "heldout" / "heldout-sheet-red"


@pytest.fixture(scope="module")
def red(tmp_path_factory):
    s = Session.open(shutil.copytree(DATA, tmp_path_factory.mktemp("heldout") / DATA.name))
    e = run(estimate_job(s))
    ref = json.loads((DATA / "reference.json").read_text(encoding="utf-8"))["object"]
    return s, e, fold_regions(s, ref)


def test_the_red_inside_the_fold_within_half_a_percent_near_the_crease(red):
    """Red, 0-20 / 20-40 mm from the crease: -0.07 / +0.10 %; before the shift read every channel,
    -0.65 / -1.34 % (its entries fell below the green's share and went unshifted)."""
    s, e, (dist, concave, _) = red
    err = e.albedo / s.maps("ground_truth").albedo - 1
    ok = np.isfinite(err).all(-1) & concave
    for lo, hi in ((0, 20), (20, 40)):
        m = ok & (dist > lo) & (dist <= hi)
        assert m.sum() > 300
        assert abs(np.median(err[m, 0])) < 0.005
    assert abs(np.median(err[ok, 1])) < 0.003                   # the green reads as a dark sheet's


def test_the_red_sheet_relies_on_its_strips_as_a_white_one(red):
    """1362 pixels rely on the boundary strips (the white sheet 1341); read in the green, 0."""
    _, e, _ = red
    assert e.summary["completed_geometry"]["pixels"] > 1000
