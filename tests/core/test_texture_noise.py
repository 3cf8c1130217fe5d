"""The textures' own noise (core.estimation.noise) and the specular significance it sets.

Closed form: smooth irradiance fields times a sharp albedo pattern, each channel of each image
multiplied by (1 + s N(0, 1)): the channel sum of a grey pixel then has relative noise s / sqrt(3).
On the committed Mitsuba sessions (8192 spp) the reading stays far below what would move the
significance; with noise added to the fold behind the axis, lobes were fitted to the noise and a
row scan carried them over thousands of pixels of a matte sheet (docs/estimation.md, "Noisy textures").
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from core.estimation import estimate_job, specular
from core.estimation.noise import texture_noise
from core.progress import run
from core.session import Session, images

DATA = Path(__file__).resolve().parents[1] / "data"


def _smooth_textures(k: int = 4, shape: tuple[int, int] = (64, 128), seed: int = 0) -> np.ndarray:
    """(k, H, W, 3): k smooth irradiance fields times one sharp grey albedo pattern."""
    rng = np.random.default_rng(seed)
    h, w = shape
    y, x = np.mgrid[0:h, 0:w] / np.array([h, w])[:, None, None]
    albedo = rng.uniform(0.1, 0.9, shape)                   # changes from pixel to pixel: it cancels
    fields = [np.exp(0.8 * np.sin(2.0 * x + i) + 0.5 * np.cos(1.5 * y - i)) for i in range(k)]
    return np.stack([np.repeat((albedo * f)[..., None], 3, axis=-1) for f in fields])


@pytest.mark.parametrize("s", [0.01, 0.03, 0.1])
def test_the_noise_of_smooth_textures_is_read_within_ten_percent(s):
    tex = _smooth_textures()
    noisy = tex * (1.0 + s * np.random.default_rng(1).standard_normal(tex.shape))
    valid = np.ones(tex.shape[1:3], bool)
    assert texture_noise(noisy, valid) == pytest.approx(s / np.sqrt(3.0), rel=0.1)


def test_noise_free_textures_and_too_little_to_read_give_nothing():
    tex = _smooth_textures()
    valid = np.ones(tex.shape[1:3], bool)
    assert texture_noise(tex, valid) < 1e-3
    assert texture_noise(tex[:1] * 1.5, valid) == 0.0                 # one light: no pair
    assert texture_noise(tex[:, :8, :8], valid[:8, :8]) == 0.0        # 36 inner pixels: too few
    assert texture_noise(tex, np.zeros_like(valid)) == 0.0            # no surface


@pytest.mark.parametrize("folder", ["reference/fold-sheet-front", "reference/fold-sheet-behind",
                                    "reference/glossy", "heldout/heldout-bowl"])
def test_the_committed_references_read_below_what_moves_the_significance(folder):
    s = Session.open(DATA / folder)
    tex = np.stack([s.texture(light) for light in s.lights])
    n = texture_noise(tex, np.isfinite(s.points).all(-1))
    assert 0.0 < n < 0.005
    assert specular.significance_share(n) == specular.MIN_LOBE_SHARE


@pytest.mark.slow
def test_noisy_textures_of_a_matte_fold_get_no_lobe(tmp_path, monkeypatch):
    """7 % noise in every channel of the Lambertian fold behind the axis: lobes of the noise were fitted
    at about 20 pixels and a row scan spread them over 4000 (Ks > 0.02).  Control: the same with the
    significance not raised by the noise (443 pixels; 4469 before the interpolated lobes were checked against
    each pixel's own observations, docs/estimation.md "Matte amid glossy")."""
    work = tmp_path / "s"
    shutil.copytree(DATA / "reference" / "fold-sheet-behind", work)
    rng = np.random.default_rng(1)
    for f in sorted((work / "textures").glob("*.exr")):
        im = images.read_channels(f, ("R", "G", "B"))
        images.write_exr(f, (im * (1 + 0.07 * rng.standard_normal(im.shape))).astype(np.float32), ("R", "G", "B"))
    s = Session.open(work)
    e = run(estimate_job(s, "refined"))
    doc = json.loads((work / "results" / "estimation.json").read_text())
    assert doc["texture_noise"]["relative"] == pytest.approx(0.07 / np.sqrt(3.0), rel=0.15)
    assert doc["texture_noise"]["lobe_share"] == pytest.approx(5 * doc["texture_noise"]["relative"], rel=1e-3)
    assert int((np.nan_to_num(e.specular).max(-1) > 0.02).sum()) == 0
    assert int((e.status == 1).sum()) == 0
    monkeypatch.setattr(specular, "NOISE_SIGMAS", 0.0)
    e0 = run(estimate_job(s, "refined", results="control"))
    assert int((np.nan_to_num(e0.specular).max(-1) > 0.02).sum()) > 300
