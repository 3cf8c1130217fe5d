"""Torrance-Sparrow specular fit: closed forms, rejection rules and simulated sessions."""

from __future__ import annotations

import numpy as np
import pytest

from core.estimation import fit_specular
from core.scene import direct_radiance, dot, specular_angle
from core.session import Session, images
from core.sim import simulate_session

INTENSITY = 250000.0
TH2 = np.deg2rad(8.0)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def synthetic(n: int = 400, k: int = 5, seed: int = 0):
    """k strong-specular observations of n pixels from the contract formula.

    Returns S (k, n, 3) (specular residual = full value minus the diffuse
    part), theta, d, cos_r, usable (k, n) and the true ks (n, 3), sigma (n,).
    """
    rng = np.random.default_rng(seed)
    normals = _unit(rng.normal([0, 0, 1], 0.3, (n, 3)))
    view = _unit(normals + rng.normal(0, 0.4, (n, 3)))
    view[dot(view, normals) < 0.2] = normals[dot(view, normals) < 0.2]
    ks = rng.uniform(0.05, 0.5, (n, 3))
    sigma = rng.uniform(0.05, 0.2, n)
    albedo = rng.uniform(0.1, 0.9, (n, 3))
    mirror_v = 2 * dot(normals, view)[:, None] * normals - view     # L whose mirror is V
    out = {key: [] for key in ("S", "theta", "d", "cos_r", "usable")}
    for j in range(k):
        # spread the lights over 0 .. 7 degrees off the mirror direction
        light = _unit(mirror_v + rng.normal(0, 1, (n, 3)) * np.deg2rad(1.0 + 1.2 * j) / np.sqrt(2))
        d = rng.uniform(400.0, 600.0, n)
        full = direct_radiance(normals, view, light, d, albedo, ks, sigma, INTENSITY)
        diffuse = direct_radiance(normals, view, light, d, albedo, ks, sigma, INTENSITY, specular=False)
        theta = specular_angle(normals, view, light)
        out["S"].append(full - diffuse)
        out["theta"].append(theta)
        out["d"].append(d)
        out["cos_r"].append(dot(normals, view))
        out["usable"].append((theta < TH2) & (dot(normals, light) > 0))
    arrays = {key: np.array(v) for key, v in out.items()}
    return arrays, ks, sigma


def test_noise_free_closed_form_is_recovered():
    obs, ks, sigma = synthetic()
    fit_ks, fit_sigma, ok = fit_specular(obs["S"], obs["theta"], obs["d"], obs["cos_r"], obs["usable"], INTENSITY)
    assert fit_ks.shape == (400, 3) and fit_sigma.shape == (400,) and ok.dtype == bool
    assert fit_ks.dtype == np.float64 and fit_sigma.dtype == np.float64
    expect = (obs["usable"].sum(0) >= 2)
    assert ok.sum() > 0.9 * expect.sum()
    assert not ok[~expect].any()
    assert np.max(np.abs(fit_sigma[ok] / sigma[ok] - 1)) < 1e-6
    assert np.max(np.abs(fit_ks[ok] / ks[ok] - 1)) < 1e-6
    assert np.isnan(fit_ks[~ok]).all() and np.isnan(fit_sigma[~ok]).all()


@pytest.mark.parametrize("weighted", [True, False])
def test_two_observations_suffice_exactly(weighted):
    obs, ks, sigma = synthetic(k=5, seed=3)
    use = obs["usable"].copy()
    # keep exactly the first two usable observations of each pixel
    use &= np.cumsum(use, 0) <= 2
    fit_ks, fit_sigma, ok = fit_specular(obs["S"], obs["theta"], obs["d"], obs["cos_r"], use, INTENSITY,
                                         weighted=weighted)
    assert ok.sum() > 250
    assert np.max(np.abs(fit_sigma[ok] / sigma[ok] - 1)) < 1e-6
    assert np.max(np.abs(fit_ks[ok] / ks[ok] - 1)) < 1e-6


def test_multiplicative_noise_error_is_bounded():
    obs, ks, sigma = synthetic(n=2000, k=5, seed=1)
    rng = np.random.default_rng(5)
    errors = {}
    for level in (0.01, 0.03):
        noisy = obs["S"] * (1.0 + level * rng.standard_normal(obs["S"].shape))
        fit_ks, fit_sigma, ok = fit_specular(noisy, obs["theta"], obs["d"], obs["cos_r"], obs["usable"], INTENSITY)
        e_sigma = np.median(np.abs(fit_sigma[ok] / sigma[ok] - 1))
        e_ks = np.median(np.abs(fit_ks[ok] / ks[ok] - 1))
        errors[level] = (e_sigma, e_ks)
        print(f"multiplicative noise {level:.0%}: median |rel err| sigma {e_sigma:.4f}, Ks {e_ks:.4f}, "
              f"fitted {ok.sum()} / {(obs['usable'].sum(0) >= 2).sum()}")
        assert ok.sum() > 1000
    # small noise, small error; the error grows with the noise
    assert errors[0.01][0] < 0.03 and errors[0.01][1] < 0.03
    assert errors[0.03][0] < 0.08 and errors[0.03][1] < 0.08
    assert errors[0.03][0] > errors[0.01][0]


def one_pixel(thetas, s_values, d=500.0, cos_r=0.9):
    """(k, 1) arrays for one pixel with grey residuals ``s_values``."""
    k = len(thetas)
    S = np.repeat(np.asarray(s_values, float)[:, None, None], 3, axis=2)
    return (S, np.asarray(thetas, float)[:, None], np.full((k, 1), d), np.full((k, 1), cos_r),
            np.ones((k, 1), bool))


def model_values(thetas, ks=0.3, sigma=0.1, d=500.0, cos_r=0.9):
    t = np.asarray(thetas, float)
    return INTENSITY / d ** 2 * ks / cos_r * np.exp(-t ** 2 / (2 * sigma ** 2))


def test_one_pixel_by_hand():
    thetas = np.deg2rad([1.0, 4.0, 7.0])
    S, th, d, c, u = one_pixel(thetas, model_values(thetas))
    ks, sigma, ok = fit_specular(S, th, d, c, u, INTENSITY)
    assert ok[0]
    assert sigma[0] == pytest.approx(0.1, rel=1e-9)
    assert ks[0] == pytest.approx([0.3, 0.3, 0.3], rel=1e-9)


@pytest.mark.parametrize("case", ["single", "identical", "tiny spread", "negative", "rising", "flat",
                                  "too bright", "unusable", "behind", "no observations"])
def test_non_physical_or_undetermined_fits_are_rejected(case):
    thetas = np.deg2rad([2.0, 6.0])
    values = model_values(thetas)
    kw = {}
    if case == "single":
        thetas, values = thetas[:1], values[:1]
    elif case == "identical":
        thetas = np.deg2rad([4.0, 4.0])
        values = model_values(thetas) * [1.0, 1.1]
    elif case == "tiny spread":
        thetas = np.deg2rad([4.0, 4.05])                    # sqrt(4.05^2 - 4^2) = 0.64 deg < 1 deg
        values = model_values(thetas)
    elif case == "negative":
        values = values * [1.0, -1.0]
    elif case == "rising":                                  # brighter away from the mirror: sigma^2 < 0
        values = values[::-1]
    elif case == "flat":                                    # no fall-off: sigma infinite
        values = np.full(2, values[0])
    elif case == "too bright":                              # 2 pi sigma^2 Ks = 2 pi 0.0025 * 200 > 1
        values = model_values(thetas, ks=200.0, sigma=0.05)
    elif case == "behind":
        kw["cos_r"] = -0.5
    S, th, d, c, u = one_pixel(thetas, values, **kw)
    if case == "unusable":
        u[1] = False
    if case == "no observations":
        S, th, d, c, u = S[:0], th[:0], d[:0], c[:0], u[:0]
    ks, sigma, ok = fit_specular(S, th, d, c, u, INTENSITY)
    assert ok.shape == (1,) and not ok[0]
    assert np.isnan(sigma[0]) and np.isnan(ks[0]).all()


def test_a_negative_channel_is_rejected_and_negative_observations_are_dropped():
    thetas = np.deg2rad([1.0, 4.0, 7.0])
    good = model_values(thetas)
    # pixel 0: one channel's residual negative in every observation -> Ks_c < 0 -> rejected
    # pixel 1: a third observation with a negative residual is dropped, the other two fit exactly
    S = np.zeros((3, 2, 3))
    S[:, 0, :] = good[:, None]
    S[:, 0, 2] = -0.1 * good
    S[:, 1, :] = good[:, None]
    S[2, 1, :] = -0.01
    th = np.repeat(thetas[:, None], 2, 1)
    ks, sigma, ok = fit_specular(S, th, np.full((3, 2), 500.0), np.full((3, 2), 0.9), np.ones((3, 2), bool),
                                 INTENSITY)
    assert ok.tolist() == [False, True]
    assert sigma[1] == pytest.approx(0.1, rel=1e-9)
    assert ks[1] == pytest.approx([0.3] * 3, rel=1e-9)


def test_bad_pixels_do_not_disturb_good_ones():
    obs, ks, sigma = synthetic(n=50, seed=2)
    ref_ks, ref_sigma, ref_ok = fit_specular(obs["S"], obs["theta"], obs["d"], obs["cos_r"], obs["usable"],
                                             INTENSITY)
    S = obs["S"].copy()
    S[:, ::2] = np.nan                                       # every other pixel garbage
    fit_ks, fit_sigma, ok = fit_specular(S, obs["theta"], obs["d"], obs["cos_r"], obs["usable"], INTENSITY)
    assert not ok[::2].any()
    assert np.array_equal(ok[1::2], ref_ok[1::2])
    assert np.array_equal(fit_sigma[1::2], ref_sigma[1::2], equal_nan=True)


def test_shape_mismatch_is_an_error():
    obs, _, _ = synthetic(n=10, k=3)
    with pytest.raises(ValueError, match="cos_r"):
        fit_specular(obs["S"], obs["theta"], obs["d"], obs["cos_r"][:2], obs["usable"], INTENSITY)
    with pytest.raises(ValueError, match="S must be"):
        fit_specular(obs["S"][..., :2], obs["theta"], obs["d"], obs["cos_r"], obs["usable"], INTENSITY)


# ---------------------------------------------------------------- simulator
@pytest.fixture(scope="module", params=["sphere", "vase"])
def simulated(request, tmp_path_factory):
    """Specular residuals of a simulated session against the exact diffuse part (true N and rho)."""
    out = tmp_path_factory.mktemp(request.param)
    simulate_session(out, request.param, size=(128, 64), lights="all", interreflection=False)
    s = Session.open(out)
    gt = s.maps("ground_truth")
    normals = images.read_channels(out / "ground_truth" / "normals.exr", ("X", "Y", "Z")).astype(np.float64)
    pts = s.points.astype(np.float64)
    valid = s.valid
    rig = s.rig
    view = rig.view_vectors(pts)
    cos_r = dot(normals, view)
    obs = {key: [] for key in ("S", "theta", "d", "cos_r", "usable")}
    for light in s.lights:
        lv, d = rig.light_vectors(pts, light)
        tex = s.texture(light).astype(np.float64)
        diffuse = direct_radiance(normals, view, lv, d, gt.albedo, gt.specular, gt.roughness,
                                  rig.light_intensity, specular=False)
        theta = specular_angle(normals, view, lv)
        strong = valid & (theta < TH2) & (dot(normals, lv) > 0) & (cos_r > 0) & (tex.max(-1) < rig.full_scale)
        obs["S"].append((tex - diffuse)[valid])
        obs["theta"].append(theta[valid])
        obs["d"].append(d[valid])
        obs["cos_r"].append(cos_r[valid])
        obs["usable"].append(strong[valid])
    arrays = {key: np.array(v) for key, v in obs.items()}
    return request.param, arrays, gt.specular[valid], gt.roughness[valid], rig.light_intensity


def test_simulated_session_is_recovered(simulated):
    name, obs, ks_true, sigma_true, intensity = simulated
    ks, sigma, ok = fit_specular(obs["S"], obs["theta"], obs["d"], obs["cos_r"], obs["usable"], intensity)
    twice = obs["usable"].sum(0) >= 2
    assert ok.sum() > 0.5 * twice.sum() and ok.sum() > 500
    e_sigma = np.abs(sigma[ok] / sigma_true[ok] - 1)
    e_ks = np.abs(ks[ok] / ks_true[ok] - 1)
    print(f"{name}: fitted {ok.sum()} of {twice.sum()} pixels seen twice; median |rel err| "
          f"sigma {np.median(e_sigma):.2e}, Ks {np.median(e_ks):.2e}; 99th pct {np.percentile(e_sigma, 99):.2e}, "
          f"{np.percentile(e_ks, 99):.2e}")
    assert np.median(e_sigma) <= 0.05 and np.median(e_ks) <= 0.05
    # float32 textures and normals are the only error source: far below the target
    assert np.percentile(e_sigma, 99) < 1e-3 and np.percentile(e_ks, 99) < 1e-3
    if name == "vase":   # the glaze and the cobalt zigzag are both seen (the red bands never twice)
        materials = np.unique(np.round(sigma_true[ok].astype(np.float64), 4))
        assert {0.09, 0.14} <= set(materials.tolist())
        for s in materials:
            sel = np.isclose(sigma_true[ok], s)
            assert np.median(sigma[ok][sel]) == pytest.approx(s, rel=1e-3)


@pytest.mark.parametrize("diffuse_over_lobe, expected", [(2.0, True), (8.0, True), (12.0, False), (50.0, False)])
def test_a_lobe_counts_only_where_it_stands_out_of_the_diffuse_prediction(diffuse_over_lobe, expected):
    """``lobe_significant``: the fitted lobe must reach MIN_LOBE_SHARE (10 %) of the diffuse part at
    its strongest strong observation; the same exact fits with a diffuse part 2 to 50 times larger."""
    from core.estimation.specular import MIN_LOBE_SHARE, lobe_significant
    a, _, _ = synthetic()
    ks, sigma, ok = fit_specular(a["S"], a["theta"], a["d"], a["cos_r"], a["usable"], INTENSITY)
    assert ok.mean() > 0.95
    s_sum = a["S"].sum(-1)
    peak = np.where(a["usable"], s_sum, 0.0).max(0)
    diffuse = np.broadcast_to(diffuse_over_lobe * peak, s_sum.shape)     # the same diffuse part under every light
    sig = lobe_significant(diffuse, a["theta"], a["d"], a["cos_r"], a["usable"], ks, sigma, INTENSITY)
    assert MIN_LOBE_SHARE == 0.1
    assert np.all(sig[ok] == expected)
    assert not sig[~ok].any()
    # no strong observation: nothing to tell the lobe from
    none = lobe_significant(diffuse, a["theta"], a["d"], a["cos_r"], np.zeros_like(a["usable"]), ks, sigma, INTENSITY)
    assert not none.any()


def test_an_observation_showing_no_lobe_refutes_a_lobe_fitted_from_a_tail():
    """``lobe_consistent``: the fit reads only positive residuals.  Two noisy ones at 16 and 18
    degrees (reduced 0.0014, 0.0002) extrapolate to a narrow, tall lobe (Ks about 0.5, sigma about
    4 degrees: the matte Mitsuba bowl's); the pixel's observation at 2 degrees, residual 0, refutes it.
    Exact lobes, the synthetic set's, are never refuted; nor is a fit whose observations show at
    least a fifth of it."""
    from core.estimation.specular import lobe_consistent
    theta = np.radians([[16.0], [18.0], [2.0], [7.0]])
    d = np.full((4, 1), 500.0)
    cos_r = np.ones((4, 1))
    unit = INTENSITY / 500.0**2
    S = np.zeros((4, 1, 3))
    S[0, 0], S[1, 0] = 0.0014 * unit / 3, 0.0002 * unit / 3
    S[3, 0] = -0.004 * unit / 3
    usable = np.ones((4, 1), bool)
    ks, sigma, ok = fit_specular(S, theta, d, cos_r, usable, INTENSITY)
    assert ok[0] and ks[0].sum() > 0.3 and np.degrees(sigma[0]) < 6.0       # the tail's extrapolation
    diffuse = np.full((4, 1), 0.8 / np.pi * unit)                        # a matte surface's prediction
    assert not lobe_consistent(S.sum(-1), diffuse, theta, d, cos_r, usable, ks, sigma, INTENSITY)[0]
    # without the observations near the peak, nothing refutes it
    assert lobe_consistent(S.sum(-1), diffuse, theta, d, cos_r, usable & (theta > np.radians(10)), ks, sigma,
                           INTENSITY)[0]
    # observations near the peak showing a fifth of the lobe do not refute it
    g = np.exp(-theta[2:, 0] ** 2 / (2 * sigma[0] ** 2))
    S2 = S.copy()
    S2[2:, 0] = 0.21 * ks[0][None] * g[:, None] * unit
    assert lobe_consistent(S2.sum(-1), diffuse, theta, d, cos_r, usable, ks, sigma, INTENSITY)[0]
    # the synthetic set's exact lobes
    a, _, _ = synthetic()
    ks, sigma, ok = fit_specular(a["S"], a["theta"], a["d"], a["cos_r"], a["usable"], INTENSITY)
    diffuse = np.broadcast_to(4.0 * np.where(a["usable"], a["S"].sum(-1), 0.0).max(0), a["theta"].shape)
    assert lobe_consistent(a["S"].sum(-1), diffuse, a["theta"], a["d"], a["cos_r"], a["usable"], ks, sigma,
                           INTENSITY)[ok].all()
