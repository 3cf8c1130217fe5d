"""The pixel inspector's numerics and the viewer's maps, on a cylinder with closed-form textures.

The synthetic cylinder (radius 100 mm about the axis) is lit by five
candidates; its textures are the contract's direct shading with the
cylinder's exact normals and known albedo, Ks and sigma, and the results
folder holds exactly those maps.  The inspector must then find the angles and
classes the geometry gives, and reduced values on the Torrance-Sparrow curve.
"""

from __future__ import annotations

import numpy as np
import pytest

from core.errors import InvalidSession
from core.estimation import albedo_difference, display_range, fitted_curve, inspection_job, result_maps
from core.progress import run
from core.scene import direct_radiance, specular_angle
from core.session import RGB, Rig, write_exr, write_results
from tests.conftest import synthetic_points

W, H = 128, 16
LIGHTS = (5, 27, 32, 39, 50)
RHO = np.array([0.5, 0.4, 0.3])
KS = np.array([0.10, 0.08, 0.06])
SIGMA = 0.12
PIXEL = (8, 40)


def exact(rig: Rig, pts: np.ndarray, light: int):
    """Exact normals, view, light vectors and distances of the cylinder (H, W, 3), (H, W)."""
    n = pts.astype(np.float64).copy()
    n[..., 1] = 0.0
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    v = rig.view_vectors(pts.astype(np.float64))
    lv, d = rig.light_vectors(pts.astype(np.float64), light)
    return n, v, lv, d


@pytest.fixture
def cylinder(make_session):
    rig = Rig.load(width=W)
    pts = synthetic_points(rig, H)
    tex = {}
    for light in LIGHTS:
        n, v, lv, d = exact(rig, pts, light)
        tex[light] = direct_radiance(n, v, lv, d, RHO, KS, np.full((H, W), SIGMA), rig.light_intensity)
        tex[light] = np.where(np.isnan(pts[..., :1]), np.nan, tex[light]).astype(np.float32)
    s = make_session(width=W, height=H, lights=LIGHTS, points=pts, textures=tex)
    valid = s.valid
    folder = s.root / "results"
    folder.mkdir()
    full = np.where(valid[..., None], 1.0, np.nan)
    status = np.where(valid, 1, 0).astype(np.uint8)
    summary = {"lights": list(LIGHTS), "thresholds": {"th1_deg": 20.0, "th2_deg": 8.0}, "normal_window": 5}
    write_results(folder, RHO * full, KS * full, SIGMA * full[..., 0], status, summary, valid)
    return s


def test_pixel_observations_match_the_closed_form(cylinder):
    insp = run(inspection_job(cylinder, "results"))
    assert insp.normal_window == 5 and insp.lights == list(LIGHTS) and insp.th2_deg == 8.0
    h, k = PIXEL
    obs = insp.pixel(h, k)
    rig = cylinder.rig
    pts = cylinder.points
    assert obs.surface and list(obs.lights) == list(LIGHTS) and obs.status == 1
    np.testing.assert_allclose(obs.albedo, RHO, rtol=1e-6)
    np.testing.assert_allclose(obs.ks, KS, rtol=1e-6)
    assert obs.sigma == pytest.approx(SIGMA, rel=1e-6)
    kinds = dict(zip(obs.lights.tolist(), obs.kinds, strict=True))
    for i, light in enumerate(LIGHTS):
        n, v, lv, d = exact(rig, pts, light)
        t = float(np.degrees(specular_angle(n[h, k], v[h, k], lv[h, k])))
        lit = float(np.dot(n[h, k], lv[h, k])) > 0
        np.testing.assert_allclose(obs.value[i], cylinder.texture(light)[h, k], rtol=1e-6)
        if not lit:
            assert kinds[light] == "none" and np.isnan(obs.theta_deg[i]) and np.isnan(obs.reduced[i])
            continue
        assert obs.theta_deg[i] == pytest.approx(t, abs=0.3)          # estimated normals vs the exact ones
        want = "specular" if t < 8 else "diffuse" if t > 20 else "none"
        assert kinds[light] == want, (light, t)
        z = KS.sum() * np.exp(-np.radians(t) ** 2 / (2 * SIGMA ** 2))
        # the observation lies on the fitted curve (relative to the lobe's peak)
        assert abs(obs.reduced[i] - z) < 0.02 * KS.sum(), (light, obs.reduced[i], z)
    # 27 and 32 strongly specular, 39 between the thresholds, 5 and 50 diffuse-only
    assert kinds == {5: "diffuse", 27: "specular", 32: "specular", 39: "none", 50: "diffuse"}
    assert "between" in obs.reasons[LIGHTS.index(39)] and "> th1" in obs.reasons[LIGHTS.index(5)]
    # the curve samples: Ks_sum at theta 0, e^-1/2 of it at sigma, spanning the observations
    assert obs.curve[0] == pytest.approx(KS.sum())
    at_sigma = np.interp(np.degrees(SIGMA), obs.curve_theta_deg, obs.curve)
    assert at_sigma == pytest.approx(KS.sum() * np.exp(-0.5), rel=1e-3)
    assert obs.curve_theta_deg[-1] >= np.nanmax(obs.theta_deg)


def test_counts_and_pixels_off_the_surface(cylinder):
    insp = run(inspection_job(cylinder, "results"))
    for h, k in ((8, 40), (3, 70), (12, 100), (5, 2)):
        obs = insp.pixel(h, k)
        assert insp.diffuse_count[h, k] == obs.count("diffuse")
        assert insp.specular_count[h, k] == obs.count("specular")
    assert insp.specular_count[8, 40] == 2
    off = insp.pixel(0, 10)                                   # row 0 is NaN in the synthetic range
    assert not off.surface and off.kinds == ["none"] * len(LIGHTS) and np.isnan(off.reduced).all()
    assert np.isnan(insp.diffuse_count[0, 10])
    with pytest.raises(IndexError):
        insp.pixel(H, 0)
    assert fitted_curve(np.full(3, np.nan), 0.1, 30)[0].size == 0


def test_result_maps_difference_and_residuals(cylinder):
    maps = result_maps(cylinder, "results")
    assert set(maps) == {"albedo", "Ks", "sigma", "status", "completed geometry"}
    np.testing.assert_array_equal(maps["albedo"], cylinder.maps("results").albedo)
    assert np.all(maps["status"][cylinder.valid] == 1)
    # Fig. 11: sum over RGB of |A - B| against a second folder with albedo 0.9 times
    other = cylinder.maps("other")
    other.folder.mkdir()
    other.write(albedo=0.9 * maps["albedo"])
    diff = albedo_difference(cylinder, "results", "other")
    ok = cylinder.valid
    np.testing.assert_allclose(diff[ok], 0.1 * RHO.sum(), rtol=1e-5)
    assert np.isnan(diff[~ok]).all()
    # residual files: per light the mean over RGB, RMS over lights and channels
    res = cylinder.root / "results" / "residuals"
    res.mkdir()
    a = np.where(ok[..., None], np.array([0.3, 0.0, -0.3]), np.nan)
    write_exr(res / "light_27.exr", a, RGB)
    write_exr(res / "light_32.exr", 2 * a, RGB)
    maps = result_maps(cylinder, "results")
    np.testing.assert_allclose(maps["residual light 27"][ok], 0.0, atol=1e-7)
    rms = np.sqrt((0.18 / 3 + 0.72 / 3) / 2)
    np.testing.assert_allclose(maps["residual RMS"][ok], rms, rtol=1e-5)
    assert display_range("residual light 32", 2 * a.mean(-1) + 0.1)[0] < 0 < display_range("status", a)[1]


def test_result_maps_offer_the_completed_geometry(cylinder):
    """completed_geometry.png (issue 12) is a map a viewer offers: 1 scanned geometry only, 2 relied on
    completed geometry, NaN off the surface; its colour range is fixed to those two codes."""
    from core.estimation.maps import COMPLETED_MAP
    from core.session import images
    ok = cylinder.valid
    geo = np.where(ok, 1, 0).astype(np.uint8)
    geo[ok & (np.arange(W)[None, :] < W // 2)] = 2
    images.write_png(cylinder.root / "results" / "completed_geometry.png", geo)
    maps = result_maps(cylinder, "results")
    g = maps[COMPLETED_MAP]
    assert np.isnan(g[~ok]).all() and set(np.unique(g[ok])) == {1.0, 2.0}
    assert np.array_equal(g[ok] == 2, (np.arange(W)[None, :] < W // 2).repeat(H, 0)[ok])
    assert display_range(COMPLETED_MAP, g) == (1.0, 2.0)
    images.write_png(cylinder.root / "results" / "completed_geometry.png", geo[:-1])
    with pytest.raises(InvalidSession, match="completed_geometry.png: is"):
        result_maps(cylinder, "results")
