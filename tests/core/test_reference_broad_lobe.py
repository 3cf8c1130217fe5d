"""A broad coloured lobe against Mitsuba 3: tests/data/heldout/heldout-vase-broad-colour.

The glossy vase's shape with albedo (0.8, 0.5, 0.3), Ks (0.12, 0.09, 0.06) and sigma 0.3 rad (17 deg: at th1 =
20 deg the lobe is still 46 % of its peak, so the diffuse-only observations carry much of it); 256 x 96, 15
lights, 512 spp (``scripts/render_reference.py heldout-vase-broad-colour``).  Before albedo and lobe were
settled together (docs/estimation.md, "Broad lobes") the albedo read 7.07 %, direct Ks 21.5 % and sigma
14.0 % off (medians); 2.94 / 6.9 / 4.8 % now.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.conftest import estimated_with_truth

DATA = Path(__file__).resolve().parents[1] / "data" / "heldout" / "heldout-vase-broad-colour"
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def broad(tmp_path_factory: pytest.TempPathFactory) -> dict:
    s, maps = estimated_with_truth(tmp_path_factory, DATA)
    return {"valid": s.valid, **maps}


def test_the_albedo_under_a_broad_lobe(broad: dict) -> None:
    v = broad["valid"]
    err = np.abs(broad["albedo"][v] / broad["true_albedo"][v] - 1.0)
    assert float(np.nanmedian(err)) < 0.035


def test_the_broad_lobe_itself(broad: dict) -> None:
    d = broad["valid"] & (broad["status"] == 1)
    assert d.sum() > 6000
    for c in range(3):       # each channel: the lobe's colour (0.12, 0.09, 0.06) is kept
        assert float(np.median(np.abs(broad["specular"][d][:, c] / broad["true_specular"][d][:, c] - 1.0))) < 0.09, c
    assert float(np.median(np.abs(broad["roughness"][d] / broad["true_roughness"][d] - 1.0))) < 0.06
