"""Evaluation against ground truth (regions, errors, fold profile) and panel variants of the rig."""

from __future__ import annotations

import numpy as np
import pytest

from core.errors import InvalidInput
from core.estimation import ESTIMATED, WINDOW, crease_band, error_table, fold_profile, map_errors, regions
from core.selection import Panel, panel_variant
from core.session import Rig


def _fold(w=40, h=10, wrap_at=None):
    """Points and normals of a concave V along the row (crease at column w/2) or, with wrap, at column 0."""
    x = np.linspace(-100, 100, w)
    pts = np.zeros((h, w, 3))
    pts[..., 0] = x
    pts[..., 1] = np.linspace(50, -50, h)[:, None]
    pts[..., 2] = np.abs(x)
    n = np.zeros((h, w, 3))
    s = np.sign(x)
    n[..., 0] = -s / np.sqrt(2)
    n[..., 2] = 1 / np.sqrt(2)
    if wrap_at is not None:
        pts, n = np.roll(pts, wrap_at, axis=1), np.roll(n, wrap_at, axis=1)
    return pts, n, np.ones((h, w), bool)


def test_crease_band_finds_the_concave_crease_only():
    pts, n, valid = _fold()
    band = crease_band(n, pts, valid, radius_px=3)
    cols = np.flatnonzero(band.any(0))
    assert cols.min() >= 20 - 5 and cols.max() <= 20 + 5 and band[:, 20].all()
    # a ridge (z = -|x|, normals turned apart) is convex: no crease
    ridge, rn = pts * [1, 1, -1], n * [-1, 1, 1]
    assert not crease_band(rn, ridge, valid, radius_px=3).any()


def test_crease_band_wraps_around_the_seam():
    pts, n, valid = _fold(wrap_at=20)                 # crease now between columns 39 and 0
    valid[:, 16:24] = False                           # the boards' far edges, as a scan's unseen back
    band = crease_band(n, pts, valid, radius_px=2, wrap=True)
    assert band[:, 0].all() and band[:, -1].all() and not band[:, 10:30].any()
    assert not crease_band(n, pts, valid, radius_px=2, wrap=False)[:, 0].any()


def test_map_errors_and_table():
    truth = np.full((4, 5, 3), 0.5)
    est = truth.copy()
    est[0, 0] = 0.6                                  # +20 % on one pixel
    est[1, 1] = np.nan                               # left out
    mask = np.ones((4, 5), bool)
    e = map_errors(est, truth, mask)
    assert e["n"] == 19 and e["rel_median"] == 0.0
    assert e["rel_p90"] == pytest.approx(0.0) and map_errors(est, truth, mask & (np.arange(5) == 0))["rel_p90"] > 0.1
    zero = map_errors(np.full((4, 5), 0.1), np.zeros((4, 5)), mask)
    assert zero["rel_n"] == 0 and np.isnan(zero["rel_median"]) and zero["abs_median"] == pytest.approx(0.1)
    status = np.full((4, 5), WINDOW, np.uint8)
    status[0] = ESTIMATED
    masks = regions(mask, status, np.zeros((4, 5), bool))
    assert masks["directly estimated"].sum() == 5 and masks["interpolated"].sum() == 15
    assert not masks["near crease"].any()
    rows = error_table({"albedo": est, "specular": None}, {"albedo": truth, "specular": truth}, masks)
    assert {r["region"] for r in rows} == set(masks) and {r["map"] for r in rows} == {"albedo"}


def test_fold_profile_medians_the_band():
    a = np.zeros((10, 4, 1))
    a[4:6, :, 0] = np.arange(4)
    a[4, 2] = 100.0                                   # median of two rows with one outlier: their mean
    valid = np.ones((10, 4), bool)
    valid[:, 3] = False
    p = fold_profile(a, valid)
    assert p.shape == (4, 1) and np.isnan(p[3, 0])
    np.testing.assert_allclose(p[:2, 0], [0, 1])


def test_panel_variant():
    rig = Rig.load(width=16)
    same = panel_variant(rig, Panel())
    np.testing.assert_allclose(same.lights_head, rig.lights_head)
    assert same.light_intensity == pytest.approx(rig.light_intensity)
    near = panel_variant(rig, Panel(camera_mm=400.0, orientation="wide", pitch_mm=25.0))
    assert near.camera_head[2] == 400.0 and np.all(near.lights_head[:, 2] == 380.0)
    np.testing.assert_allclose(near.lights_head[:, 0], rig.lights_head[:, 1] / 2)
    assert near.light_intensity == pytest.approx(rig.light_intensity * 0.64)
    with pytest.raises(InvalidInput, match="tall or wide"):
        panel_variant(rig, Panel(orientation="diagonal"))
