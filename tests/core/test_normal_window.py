"""The normal window from the scan's own noise: the noise estimate and the closed-form normal noise."""

from __future__ import annotations

import numpy as np
import pytest

from core.scene.normal_window import TARGET_DEG, WINDOWS, choose_window, normal_noise_deg, range_noise_mm
from core.scene.normals import angular_error_deg, pitches, quadratic_normals
from core.session import Rig
from core.sim import SimOptions, Simulator, load_object


@pytest.fixture(scope="module")
def sphere_scans():
    """The sphere at 256 x 128 without and with range noise: (points, camera, true normals) by noise."""
    rig = Rig.load(width=256)
    out = {}
    for noise in (0.0, 0.1, 0.2):
        sim = Simulator(load_object("sphere"), rig, 128, SimOptions(range_noise=noise, seed=3))
        pts = sim.range_image()
        true = pts / np.linalg.norm(pts, axis=-1, keepdims=True)
        out[noise] = (pts, rig.camera_world(), true)
    return out


@pytest.mark.parametrize("noise", [0.1, 0.2])
def test_range_noise_is_recovered(sphere_scans, noise):
    pts, _, _ = sphere_scans[noise]
    assert range_noise_mm(pts) == pytest.approx(noise, rel=0.1)


def test_noise_free_scan_has_almost_none(sphere_scans):
    pts, _, _ = sphere_scans[0.0]
    assert range_noise_mm(pts) < 0.02


@pytest.mark.parametrize("w", [5, 9, 13])
def test_predicted_normal_noise_matches_the_measured_scatter(sphere_scans, w):
    # the fit is linear in the points: the angle between the noisy and the noise-free fit's normal
    # is the noise through two fixed filters, so its RMS is the closed form (a larger window's own
    # bias on the curved surface is the same in both and drops out)
    pts, cam, _ = sphere_scans[0.2]
    clean = sphere_scans[0.0][0]
    err = angular_error_deg(quadratic_normals(pts, cam, w), quadratic_normals(clean, cam, w))
    rows = slice(54, 74)                                     # the equator band: one pitch, full windows
    measured = np.sqrt(np.nanmean(err[rows] ** 2))
    pu, pv = pitches(pts[rows])
    assert measured == pytest.approx(normal_noise_deg(0.2, pu, pv, w), rel=0.1)


def test_choice_is_the_smallest_window_under_target(sphere_scans):
    assert choose_window(sphere_scans[0.0][0]).w == 5
    pts = sphere_scans[0.2][0]
    c = choose_window(pts)
    assert c.w > 5 and c.normal_noise_deg <= TARGET_DEG
    pu, pv = pitches(pts)
    smaller = WINDOWS[WINDOWS.index(c.w) - 1]
    assert normal_noise_deg(c.range_noise_mm, pu, pv, smaller) > TARGET_DEG
    # a larger window scatters less: the measured error on the noisy sphere falls with it
    cam, true = sphere_scans[0.2][1], sphere_scans[0.2][2]
    e5 = np.nanmedian(angular_error_deg(quadratic_normals(pts, cam, 5), true))
    ec = np.nanmedian(angular_error_deg(quadratic_normals(pts, cam, c.w), true))
    assert ec < 0.6 * e5
