"""Dense non-uniform reflectance against Mitsuba 3: the banded vase (tests/data/heldout/heldout-vase-banded).

The glossy vase's shape in four height bands x four azimuth quadrants of four materials (reference.json):
the committed glossy vase's lobe (Ks 0.2, sigma 0.1 rad), a weak broad one (0.05, 0.25), matte, and a sharp
coloured one ((0.4, 0.3, 0.2), 0.06), each with its own albedo; 256 x 96, 15 lights, 1024 spp
(``scripts/render_reference.py heldout-vase-banded``; docs/estimation.md, "Matte amid glossy").  Errors are
medians over each material's pixels off its borders (3 x 3 erosion of the ground truth's cells).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from tests.conftest import estimated_with_truth

DATA = Path(__file__).resolve().parents[1] / "data" / "heldout" / "heldout-vase-banded"
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def banded(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The estimate (refined) and, per material, the pixels of its cells off their borders."""
    s, out = estimated_with_truth(tmp_path_factory, DATA)
    materials = json.loads((DATA / "reference.json").read_text())["object"]["materials"]
    rho = np.array([m[0] for m in materials])
    dist = np.linalg.norm(out["true_albedo"][:, :, None, :] - rho[None, None], axis=-1)      # (H, W, 4)
    cell = np.where(s.valid, np.argmin(np.nan_to_num(dist, nan=9.0), axis=-1), -1)
    out["cells"] = [ndimage.binary_erosion(cell == i, np.ones((3, 3))) for i in range(len(materials))]
    out["materials"] = materials
    return out


def _rel(est: np.ndarray, true: np.ndarray) -> float:
    return float(np.nanmedian(np.abs(est / true - 1.0)))


def test_a_matte_patch_amid_glossy_ones_keeps_no_lobe(banded: dict) -> None:
    """The matte cells' pixels showed no highlight where the others did, yet the window and the row scan
    brought them their neighbours' lobes: 1881 of their 4758 pixels had Ks > 0.02 (median 0.15).  A lobe
    that a pixel's own observations refute, where none shows a lobe, leaves it matte now."""
    matte = banded["cells"][2]
    ks = banded["specular"][matte].mean(-1)
    assert matte.sum() > 4000
    assert np.count_nonzero(ks > 0.02) < 0.01 * matte.sum(), np.count_nonzero(ks > 0.02)
    assert np.count_nonzero(banded["status"][matte] == 1) > 1500          # estimated, with no lobe


@pytest.mark.parametrize("i, ks_tol, sigma_tol, albedo_tol", [(0, 0.02, 0.02, 0.005), (1, 0.05, 0.05, 0.01),
                                                              (3, 0.03, 0.03, 0.005)])
def test_each_patch_keeps_its_own_lobe(banded: dict, i: int, ks_tol: float, sigma_tol: float,
                                       albedo_tol: float) -> None:
    """Directly estimated pixels of the glossy cells: Ks per channel and sigma near their own material's
    (measured 0.8 / 0.8 %, 2.2 / 1.9 %); the broad weak lobe 2.2-2.6 / 2.0 %, its albedo 0.63 % (it reaches
    into the diffuse-only observations: -10.7 / 7.8 % and +1.4 % before albedo and lobe were settled together,
    docs/estimation.md "Broad lobes"); the albedo everywhere."""
    cell = banded["cells"][i]
    direct = cell & (banded["status"] == 1)
    assert direct.sum() > 1500
    for c in range(3):
        assert _rel(banded["specular"][direct][:, c], banded["true_specular"][direct][:, c]) < ks_tol, c
    assert _rel(banded["roughness"][direct], banded["true_roughness"][direct]) < sigma_tol
    assert _rel(banded["albedo"][cell], banded["true_albedo"][cell]) < albedo_tol
    interpolated = cell & (banded["status"] == 2)
    assert _rel(banded["specular"][interpolated].mean(-1), banded["true_specular"][interpolated].mean(-1)) < 0.1


def test_the_matte_patches_albedo(banded: dict) -> None:
    matte = banded["cells"][2]
    assert _rel(banded["albedo"][matte], banded["true_albedo"][matte]) < 0.005


def test_the_window_pixels_of_the_broad_lobe_have_it_removed_from_their_albedo(banded: dict) -> None:
    """A pixel of the broad weak cell seen strongly specular fewer than twice takes its lobe from the window;
    the specular pass now removes that lobe from its diffuse-only observations too: its albedo read +2.47 %
    (signed median) while only directly estimated lobes were removed, +1.24 % now."""
    cell = banded["cells"][1]
    window = cell & (banded["status"] == 2)
    assert window.sum() > 500
    err = float(np.median(banded["albedo"][window] / banded["true_albedo"][window] - 1.0))
    assert -0.01 < err < 0.018, err
