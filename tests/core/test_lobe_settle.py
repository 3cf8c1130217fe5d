"""The albedo and a broad lobe settled together (core.estimation.lobe_settle), in closed form.

A pixel's albedo is read from one diffuse-only observation, ``rho = B_d / E_d``, which a broad lobe reaches;
its strong observations give the lobe from ``S = B - rho E``.  The passes are played out exactly: the first
fits the lobe on the raised albedo, the second removes that lobe from ``B_d`` and fits again.  Here the
module's model holds exactly (one diffuse observation: ``J L = L / E_d``), so the fixed point is the truth.
"""

from __future__ import annotations

import numpy as np
import pytest

from core.errors import InvalidInput
from core.estimation import MAX_SPECULAR_PASSES, EstimateSettings
from core.estimation.lobe_settle import MAX_RATIO, settle
from core.estimation.specular import fit_specular

I = 250000.0                                        # light intensity: I / d^2 = 1 at 500 mm
D, COS_R = 500.0, 0.9
THETA_STRONG = np.deg2rad([1.0, 4.0, 8.0, 12.0, 16.0])
E_STRONG = np.array([0.9, 0.85, 0.8, 0.75, 0.7])    # the diffuse prediction per unit albedo
THETA_D, E_D = np.deg2rad(24.0), 0.6


def lobe(ks: np.ndarray, sigma: float, theta: float | np.ndarray) -> np.ndarray:
    """(..., 3) the Torrance-Sparrow lobe of fit_specular's model at ``theta``."""
    return I / D**2 / COS_R * np.exp(-np.square(theta) / (2 * sigma**2))[..., None] * ks


def passes(rho: np.ndarray, ks: np.ndarray, sigma: float) -> dict:
    """The first and second pass of one pixel (n = 1) and settle's inputs."""
    k = THETA_STRONG.size
    theta, d, cos_r = THETA_STRONG[:, None], np.full((k, 1), D), np.full((k, 1), COS_R)
    usable = np.ones((k, 1), bool)
    B = rho * E_STRONG[:, None, None] + lobe(ks, sigma, THETA_STRONG)[:, None]          # (k, 1, 3)
    b_d = rho * E_D + lobe(ks, sigma, THETA_D)
    rho0 = b_d / E_D                                                                  # (1, 3)
    k0, s0, ok0 = fit_specular(B - rho0 * E_STRONG[:, None, None], theta, d, cos_r, usable, I)
    assert ok0.all()
    removed = lobe(k0, float(s0[0]), THETA_D)
    rho1 = (b_d - removed) / E_D
    S1 = B - rho1 * E_STRONG[:, None, None]
    k1, s1, ok1 = fit_specular(S1, theta, d, cos_r, usable, I)
    assert ok1.all()
    g = np.array([[I / D**2 / COS_R]])                                                # one diffuse-only light
    return {"args": (S1, B, theta, d, cos_r, usable, I, rho0, rho1, removed, g, np.array([[THETA_D**2]]), k1, s1,
                     ok1), "rho0": rho0, "rho1": rho1, "ks1": k1, "sigma1": s1}


def test_a_broad_lobe_settles_to_the_true_albedo_ks_and_sigma() -> None:
    rho, ks, sigma = np.array([[0.6, 0.5, 0.4]]), np.array([[0.05, 0.05, 0.05]]), 0.2
    p = passes(rho, ks, sigma)
    assert (p["rho1"] / rho - 1).min() > 0.003                       # one pass leaves the albedo high
    assert (p["ks1"] / ks - 1).max() < -0.03                         # and Ks low
    out = settle(*p["args"])
    assert out.settled.all()
    np.testing.assert_allclose(out.albedo, rho, rtol=1e-4)
    np.testing.assert_allclose(out.ks, ks, rtol=2e-3)
    np.testing.assert_allclose(out.sigma, [sigma], rtol=2e-3)


def test_the_lobe_taken_from_the_diffuse_observation_is_bounded_by_a_multiple_of_the_removed_one() -> None:
    """A broader lobe whose fixed point lies beyond the bound: the albedo stops at it, still nearer the truth."""
    rho, ks, sigma = np.array([[0.6, 0.5, 0.4]]), np.array([[0.05, 0.05, 0.05]]), 0.3
    p = passes(rho, ks, sigma)
    out = settle(*p["args"])
    bound = p["rho0"] - MAX_RATIO * (p["rho0"] - p["rho1"])
    np.testing.assert_allclose(out.albedo, bound, rtol=1e-5)
    assert (np.abs(out.albedo - rho) < np.abs(p["rho1"] - rho)).all()
    assert (np.abs(out.ks - ks) < np.abs(p["ks1"] - ks)).all()


def test_a_sharp_lobe_that_misses_the_diffuse_observation_is_left_as_it_was() -> None:
    rho, ks, sigma = np.array([[0.6, 0.5, 0.4]]), np.array([[0.3, 0.3, 0.3]]), 0.05
    p = passes(rho, ks, sigma)
    out = settle(*p["args"])
    np.testing.assert_allclose(out.albedo, p["rho1"], rtol=1e-9)
    np.testing.assert_allclose(out.ks, p["ks1"], rtol=1e-9)
    np.testing.assert_allclose(out.albedo, rho, rtol=1e-6)


def test_a_pixel_whose_fit_failed_is_returned_unchanged() -> None:
    rho, ks, sigma = np.array([[0.6, 0.5, 0.4]]), np.array([[0.05, 0.05, 0.05]]), 0.2
    args = list(passes(rho, ks, sigma)["args"])
    args[-1] = np.array([False])
    out = settle(*args)
    assert not out.settled.any()
    np.testing.assert_array_equal(out.albedo, args[8])
    np.testing.assert_array_equal(out.S, args[0])


def test_estimate_settings_refuse_a_pass_count_out_of_range() -> None:
    EstimateSettings(specular_passes=MAX_SPECULAR_PASSES).check()
    for bad in (-1, MAX_SPECULAR_PASSES + 1, True, 1.0):
        with pytest.raises(InvalidInput, match="specular_passes"):
            EstimateSettings(specular_passes=bad).check()          # type: ignore[arg-type]
