"""A broad coloured lobe against Mitsuba 3: tests/data/heldout/heldout-vase-broad-colour.

The glossy vase's shape with albedo (0.8, 0.5, 0.3), Ks (0.12, 0.09, 0.06) and sigma 0.3 rad (17 deg: at th1 =
20 deg the lobe is still 46 % of its peak, so the diffuse-only observations carry much of it); 256 x 96, 15
lights, 512 spp (``scripts/render_reference.py heldout-vase-broad-colour``).  Before albedo and lobe were
settled together (docs/estimation.md, "Broad lobes") the albedo read 7.07 %, direct Ks 21.5 % and sigma
14.0 % off (medians); 2.94 / 6.9 / 4.8 % now.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from core.estimation import estimate_job
from core.progress import run
from core.session import Session, images

DATA = Path(__file__).resolve().parents[1] / "data" / "heldout" / "heldout-vase-broad-colour"
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def broad(tmp_path_factory: pytest.TempPathFactory) -> dict:
    root = tmp_path_factory.mktemp("broad") / "vase"
    shutil.copytree(DATA, root)
    s = Session.open(root)
    e = run(estimate_job(s, "refined", "results"))
    gt = root / "ground_truth"
    truth = {name: images.read_channels(gt / f"{name}.exr", ch)
             for name, ch in (("albedo", "RGB"), ("specular", "RGB"), ("roughness", "Y"))}
    return {"e": e, "valid": s.valid, **truth}


def test_the_albedo_under_a_broad_lobe(broad: dict) -> None:
    v, e = broad["valid"], broad["e"]
    err = np.abs(e.albedo[v] / broad["albedo"][v] - 1.0)
    assert float(np.nanmedian(err)) < 0.035


def test_the_broad_lobe_itself(broad: dict) -> None:
    e = broad["e"]
    d = broad["valid"] & (e.status == 1)
    assert d.sum() > 6000
    for c in range(3):       # each channel: the lobe's colour (0.12, 0.09, 0.06) is kept
        assert float(np.median(np.abs(e.specular[d][:, c] / broad["specular"][d][:, c] - 1.0))) < 0.09, c
    assert float(np.median(np.abs(e.roughness[d] / broad["roughness"][d][..., 0] - 1.0))) < 0.06
