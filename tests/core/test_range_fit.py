"""Range noise smoothed along the rays (core.scene.range_fit) and the noise-aware crease windows.

Closed forms: a plane seen by a camera per column, noise along each pixel's ray; the fitted points
stay on their rays and come closer to the plane, and exact or nearly exact range is left alone.
The independent renderer: the committed Mitsuba fold behind the axis with 0.1 mm of noise along
the rays.  A noisy flat face's quads saw each other (form factors of a face that has none), and
the estimate removed that light: -1.3 % on the convex side, -2.0 % at 20-40 mm from the crease
(docs/estimation.md, "Range noise").
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from core.estimation import estimate_job
from core.progress import run
from core.scene import SessionGeometry, crease_fit, range_fit
from core.scene.normals import angular_error_deg, quadratic_fit
from core.scene.range_fit import fit_range
from core.session import Session, images
from core.sim import simulate_session
from core.sim.reference import fold_regions

DATA = Path(__file__).resolve().parents[1] / "data"
H, W = 40, 60


def _plane(sigma: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Points of the plane z = 0.3 x + 0.1 y + 5 (mm) on a pixel grid, moved along their rays by
    N(0, sigma) mm; the cameras (W, 3), the plane's unit normal, the exact points."""
    hh, kk = np.mgrid[0:H, 0:W].astype(np.float64)
    exact = np.stack([2.0 * kk, -2.0 * hh, 0.6 * kk - 0.2 * hh + 5.0], axis=-1)
    cam = np.stack([2.0 * np.arange(W), np.full(W, -40.0), np.full(W, 300.0)], axis=-1)
    ray = exact - cam[None]
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    noisy = exact + sigma * np.random.default_rng(seed).standard_normal((H, W))[..., None] * ray
    n = np.array([-0.3, -0.1, 1.0]) / np.linalg.norm([-0.3, -0.1, 1.0])
    return noisy, cam, n, exact


def _off_plane_mm(points: np.ndarray, n: np.ndarray) -> np.ndarray:
    return np.einsum("...i,i->...", points - np.array([0.0, 0.0, 5.0]), n)


def test_noisy_range_moves_along_its_rays_onto_the_fitted_plane():
    noisy, cam, n, exact = _plane(0.1)
    fit = fit_range(noisy, cam, 5, wrap=False)
    assert fit.noise_mm == pytest.approx(0.1, rel=0.15) and fit.smoothed
    inner = (slice(2, -2), slice(2, -2))                  # complete windows
    before = np.sqrt(np.mean(np.square(_off_plane_mm(noisy, n)[inner])))
    after = np.sqrt(np.mean(np.square(_off_plane_mm(fit.points, n)[inner])))
    assert after < 0.45 * before                           # 25 points, 6 coefficients: about 0.4
    # each point stays on its own camera ray: a pixel keeps the direction it was seen in
    a, b = noisy - cam[None], fit.points - cam[None]
    sin = np.linalg.norm(np.cross(a, b), axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    assert np.max(sin) < 1e-9
    assert np.allclose(np.linalg.norm(b - a, axis=-1), np.abs(fit.shift_mm), atol=1e-9)
    assert np.count_nonzero(fit.shift_mm) > 0.9 * H * W


@pytest.mark.parametrize("sigma", [0.0, 0.02])
def test_exact_or_nearly_exact_range_is_left_where_it_was(sigma):
    noisy, cam, n, _ = _plane(sigma)
    fit = fit_range(noisy, cam, 5, wrap=False)
    assert fit.noise_mm < range_fit.MIN_NOISE_MM and not fit.smoothed
    assert np.array_equal(fit.points, noisy)
    assert not np.any(fit.shift_mm)
    assert np.array_equal(fit.normals, quadratic_fit(noisy, cam, 5, wrap=False, crease_aware=True)[0])


def test_the_fitted_offsets_are_the_windows_quadratic_at_the_pixel():
    """On a surface exactly quadratic in the pixel indices every window reproduces it: the offsets
    vanish, in complete windows (filters), incomplete ones (systems) and crease-aware ones alike."""
    hh, kk = np.mgrid[0:H, 0:W].astype(np.float64)
    pts = np.stack([kk, -hh, 0.01 * kk**2 + 0.02 * kk * hh - 0.015 * hh**2], axis=-1)
    cam = np.tile([30.0, -20.0, 500.0], (W, 1))
    for crease_aware in (False, True):
        off = quadratic_fit(pts, cam, 5, wrap=False, max_jump=None, crease_aware=crease_aware).offsets
        assert np.nanmax(np.abs(off)) < 1e-9
        assert np.all(np.isfinite(off))


def _along_rays(s: Session, sigma: float, seed: int = 3) -> np.ndarray:
    """(H, W, 3) float64: the session's range with N(0, sigma) mm added along every pixel's camera ray."""
    pts = np.asarray(s.points, np.float64)
    ray = pts - s.rig.camera_world()[None]
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    return pts + sigma * np.random.default_rng(seed).standard_normal(pts.shape[:2])[..., None] * ray


def _noisy_fold(tmp_path: Path, sigma: float) -> Session:
    """A copy of the Mitsuba fold behind the axis with range noise (:func:`_along_rays`)."""
    work = tmp_path / "fold"
    shutil.copytree(DATA / "reference" / "fold-sheet-behind", work)
    images.write_exr(work / "range.exr", _along_rays(Session.open(work), sigma).astype(np.float32), ("X", "Y", "Z"))
    return Session.open(work)


def test_a_noisy_flat_face_does_not_see_itself(tmp_path, monkeypatch):
    """The convex side of the fold is flat and sees nothing.  Control: the measured points."""
    s = _noisy_fold(tmp_path, 0.1)
    _, _, convex = fold_regions(s, json.loads((s.root / "reference.json").read_text())["object"])

    def convex_gather(geom: SessionGeometry) -> float:
        rows = convex.ravel()[geom.patch_pixels].all(axis=1)
        return float(np.median(np.asarray(geom.form_factors().sum(axis=1)).ravel()[rows]))

    fitted = SessionGeometry(s, use_cache=False)
    assert fitted.range_fit.noise_mm == pytest.approx(0.1, rel=0.15)
    assert convex_gather(fitted) < 0.001
    monkeypatch.setattr(range_fit, "MIN_NOISE_MM", np.inf)
    assert convex_gather(SessionGeometry(s, use_cache=False)) > 0.004


def test_noise_aware_windows_give_more_crease_pixels_their_face():
    """At a crease the centred window's misfit is the crease's plus the noise's: compared with the
    noise taken out, one-sided windows win where the crease is resolved.  The Mitsuba board with
    0.1 mm of noise, pixels within 1.5 mm of the crease."""
    s = Session.open(DATA / "reference" / "fold-board-front")
    pts, cam = _along_rays(s, 0.1), s.rig.camera_world()
    dist, _, _ = fold_regions(s, json.loads((s.root / "reference.json").read_text())["object"])
    truth = images.read_channels(s.root / "ground_truth" / "normals.exr", ("X", "Y", "Z")).astype(np.float64)
    near = dist < 1.5
    wrong = [np.mean(angular_error_deg(quadratic_fit(pts, cam, 5, crease_aware=True, noise_mm=nm)[0], truth)[near]
                     > 10.0) for nm in (0.0, 0.1)]
    assert wrong[1] < 0.8 * wrong[0]


@pytest.mark.slow
def test_the_noisy_fold_behind_the_axis_keeps_its_albedo(tmp_path):
    s = _noisy_fold(tmp_path, 0.1)
    ref = json.loads((s.root / "reference.json").read_text())["object"]
    dist, concave, convex = fold_regions(s, ref)
    e = run(estimate_job(s, "refined"))
    with np.errstate(invalid="ignore", divide="ignore"):
        err = e.albedo / s.maps("ground_truth").albedo - 1.0
    ok = np.isfinite(err).all(-1)
    assert abs(np.median(err[ok & convex])) < 0.003                      # -1.3 % with the measured points
    assert abs(np.median(err[ok & concave & (dist <= 20)])) < 0.01
    assert abs(np.median(err[ok & concave & (dist > 20) & (dist <= 40)])) < 0.01      # -2.0 %
    doc = json.loads((s.root / "results" / "estimation.json").read_text())
    assert doc["range_noise"]["mm"] == pytest.approx(0.1, rel=0.15)
    assert doc["range_noise"]["smoothed"] is True


def _noisy_sheet(tmp_path: Path, sigma: float) -> Session:
    """A copy of the Mitsuba sheet fold in front of the axis with range noise along the rays."""
    work = tmp_path / "sheet"
    shutil.copytree(DATA / "reference" / "fold-sheet-front", work)
    images.write_exr(work / "range.exr", _along_rays(Session.open(work), sigma).astype(np.float32), ("X", "Y", "Z"))
    return Session.open(work)


def test_a_crease_the_noise_hides_is_ambiguous(tmp_path):
    """The sheet's crease lies 25 mm in front of the axis, where the columns are 0.6 mm apart: with
    0.3 mm of noise no window resolves it, the centred quadratics bend sharply across the crease
    line, and those pixels are flagged; the faces are not; exact range flags nothing."""
    s = _noisy_sheet(tmp_path, 0.3)
    dist, _, _ = fold_regions(s, json.loads((s.root / "reference.json").read_text())["object"])
    fit = SessionGeometry(s, use_cache=False).range_fit
    line, faces = s.valid & (dist < 0.7), s.valid & (dist > 5.0)
    assert line.sum() > 40 and np.mean(fit.ambiguous[line]) > 0.8
    assert np.mean(fit.ambiguous[faces]) < 0.005
    exact = Session.open(DATA / "reference" / "fold-sheet-front")
    assert not SessionGeometry(exact, use_cache=False).range_fit.ambiguous.any()


@pytest.mark.parametrize(("name", "size"), [("sphere", (32, 16)), ("duck", (64, 32))])
def test_a_coarse_scan_of_a_curved_object_is_not_ambiguous(tmp_path, name, size):
    """A coarse scan's own misfit reads as noise (the smoothing applies), and its quadratics turn
    by tens of degrees per pixel all over: that is a curved surface, not a hidden crease."""
    s = simulate_session(tmp_path / name, name, size=size, lights="none")
    fit = SessionGeometry(s, use_cache=False).range_fit
    assert fit.smoothed
    assert np.count_nonzero(fit.ambiguous) < 0.01 * np.count_nonzero(s.valid)


def test_no_lobe_on_a_noisy_matte_sheet(tmp_path, monkeypatch):
    """A lobe fitted at an ambiguous pixel (to its diffuse prediction's error) is not taken as measured,
    so the row scan does not carry it along the row.  0.1 mm: one pixel on the crease line; control:
    without the rule, 122 pixels get Ks > 0.02."""
    s = _noisy_sheet(tmp_path, 0.1)

    def lobed() -> int:
        e = run(estimate_job(s, "refined", use_cache=False))
        return int(np.count_nonzero(np.nan_to_num(e.specular).max(-1) > 0.02))

    assert lobed() == 0
    doc = json.loads((s.root / "results" / "estimation.json").read_text())
    assert doc["range_noise"]["ambiguous_normals"] >= 1
    monkeypatch.setattr(crease_fit, "AMBIGUOUS_DEG", 180.0)
    assert lobed() > 50


def test_ambiguous_pixels_of_row_bands_are_the_whole_images():
    """A crease along a row, hidden by 0.15 mm of noise at 0.6 mm pitch: the ambiguous pixels compare the
    turn with its median along the columns too, which reaches beyond a band's rows of context, so they
    are found on the whole image.  Bands of 6 rows give the same (per band, 22 of 1258 pixels differed)."""
    hh, kk = np.mgrid[0:64, 0:60].astype(np.float64)
    found = 0
    for h0 in range(15, 50, 3):
        pts = np.stack([0.6 * kk, -0.6 * hh, 0.6 * np.abs(hh - h0 - 0.5)], axis=-1)
        cam = np.stack([0.6 * np.arange(60), np.full(60, -0.6 * h0), np.full(60, 400.0)], axis=-1)
        ray = pts - cam[None]
        ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
        pts = pts + 0.15 * np.random.default_rng(0).standard_normal((64, 60))[..., None] * ray
        whole = quadratic_fit(pts, cam, 5, wrap=False, crease_aware=True, noise_mm=0.15).ambiguous
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(crease_fit, "CREASE_BUDGET", 6 * 60 * 25)
            banded = quadratic_fit(pts, cam, 5, wrap=False, crease_aware=True, noise_mm=0.15).ambiguous
        assert np.array_equal(whole, banded), h0
        found += int(whole.sum())
    assert found > 500
