"""Torrance-Sparrow specular fit: roughness sigma (radians) per pixel, Ks per channel.

The caller subtracts the diffuse part (direct and interreflected), leaving the residual ``S``;
the contract's lobe (:mod:`core.scene.shading`) with the reduced value
``z = S d^2 cos(theta_r) / I`` is ``ln z = ln Ks - b theta^2``, ``b = 1 / (2 sigma^2)``.
:func:`fit_specular` fits, vectorized over pixels and observations, sigma from the channel sum
(a centred line weighted by ``S_sum^2``) and then ``Ks_c = sum(g z_c) / sum(g^2)``,
``g = exp(-b theta^2)``; a pixel with fewer than two usable observations, too little theta
spread, ``b <= 0``, ``sigma > sigma_max``, a negative Ks or ``2 pi sigma^2 Ks_c > max_lobe_albedo``
is rejected (``ok`` False, Ks and sigma NaN).  :func:`lobe_significant`: the lobe stands out of
the diffuse prediction's error; :func:`lobe_consistent`: no observation shows far less of it.
docs/specular.md, "The fit".
"""

from __future__ import annotations

import numpy as np

#: default minimum theta spread, degrees: sqrt(max theta^2 - min theta^2)
MIN_SPREAD_DEG = 1.0
#: default largest accepted roughness, radians
SIGMA_MAX = 1.0
#: default largest accepted lobe reflectance 2 pi sigma^2 Ks
MAX_LOBE_ALBEDO = 1.0
#: an observation refutes a lobe that it shows less than this share of (and by more than
#: MIN_LOBE_SHARE of the diffuse prediction)
MIN_SHOWN_SHARE = 0.2
#: a fitted lobe counts where it reaches this share of the diffuse prediction at a strong
#: observation: the prediction's own error is up to ~6 % (the Mitsuba folds, 90th percentile);
#: real lobes reach 12 % and more (docs/estimation.md, "Spurious lobes")
MIN_LOBE_SHARE = 0.1
#: and this many times the textures' own relative noise (core.estimation.noise): noise in the
#: observations reads as a lobe as a prediction error does (docs/estimation.md, "Noisy textures")
NOISE_SIGMAS = 5.0


def significance_share(noise: float) -> float:
    """The share of the diffuse prediction a lobe must reach, and an observation miss it by to refute it:
    :data:`MIN_LOBE_SHARE`, or :data:`NOISE_SIGMAS` times the textures' relative ``noise`` when larger."""
    return max(MIN_LOBE_SHARE, NOISE_SIGMAS * float(noise))


def reduced_values(S: np.ndarray, d: np.ndarray, cos_r: np.ndarray, intensity: float) -> np.ndarray:
    """``z = S d^2 cos(theta_r) / I``: the residual with distance and foreshortening removed.

    Parameters
    ----------
    S : (k, n, 3) specular residuals, contract value units.
    d : (k, n) mm, distance to the light.
    cos_r : (k, n) cos(theta_r).
    intensity : rig ``light_intensity``.

    Returns
    -------
    (k, n, 3) float64, equal to ``Ks exp(-theta^2 / (2 sigma^2))`` under the model.
    """
    scale = np.square(np.asarray(d, np.float64)) * np.asarray(cos_r, np.float64) / float(intensity)
    return np.asarray(S, np.float64) * scale[..., None]


def fit_specular(S: np.ndarray, theta: np.ndarray, d: np.ndarray, cos_r: np.ndarray, usable: np.ndarray,
                 intensity: float, *, weighted: bool = True, min_spread_deg: float = MIN_SPREAD_DEG,
                 sigma_max: float = SIGMA_MAX, max_lobe_albedo: float = MAX_LOBE_ALBEDO,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit Ks (per channel) and sigma (per pixel) from k observations of n pixels.

    Parameters
    ----------
    S : (k, n, 3) float, specular residual (observed value minus the full
        diffuse prediction), contract value units.
    theta : (k, n) float, radians, angle between V and the mirror direction L'.
    d : (k, n) float, mm, distance from the surface point to the light.
    cos_r : (k, n) float, cos of the angle between N and V.
    usable : (k, n) bool, observation may be used (strong specular, not
        saturated, finite).
    intensity : rig ``light_intensity`` (light strength times camera gain).
    weighted : weight the log-space sigma fit by ``S_sum^2`` (keyword only;
        False gives the plain log-space least squares).
    min_spread_deg : smallest accepted ``sqrt(max theta^2 - min theta^2)``, degrees.
    sigma_max : largest accepted sigma, radians.
    max_lobe_albedo : largest accepted ``2 pi sigma^2 Ks_c``.

    Returns
    -------
    ks : (n, 3) float64, specular reflectance Ks; NaN where not ok.
    sigma : (n,) float64, roughness, radians; NaN where not ok.
    ok : (n,) bool, the fit is physical and determined.
    """
    S, theta, d, cos_r = _checked_inputs(S, theta, d, cos_r, usable, intensity)
    n = theta.shape[1]

    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        z = reduced_values(S, d, cos_r, intensity)                      # (k, n, 3)
        s_sum = S.sum(-1)
        z_sum = z.sum(-1)
        use = (np.asarray(usable, bool) & np.isfinite(z).all(-1) & np.isfinite(theta)
               & (d > 0) & (cos_r > 0) & (s_sum > 0) & (z_sum > 0))
        x = np.where(use, np.square(theta), 0.0)
        y = np.where(use, np.log(np.where(use, z_sum, 1.0)), 0.0)
        if weighted:
            s_pos = np.where(use, s_sum, 0.0)
            peak = s_pos.max(0) if len(s_pos) else np.zeros(n)
            w = np.square(s_pos / np.where(peak > 0, peak, 1.0))
        else:
            w = use.astype(np.float64)
        # 1. sigma from the sum of channels
        b, sigma, ok = _sigma_fit(x, y, w, use, min_spread_deg, sigma_max)

        # 2. Ks per channel with that sigma: direct linear least squares z_c = Ks_c g
        g = np.where(use, np.exp(-x * np.where(ok, b, 0.0)[None, :]), 0.0)  # (k, n)
        zu = np.where(use[..., None], z, 0.0)
        ks = np.einsum("kn,knc->nc", g, zu) / np.einsum("kn,kn->n", g, g)[:, None]  # (n, 3)
        ok &= np.isfinite(ks).all(-1) & (ks >= 0).all(-1)
        ok &= (2.0 * np.pi * np.square(sigma)[:, None] * ks <= max_lobe_albedo).all(-1)

    ks = np.where(ok[:, None], ks, np.nan)
    sigma = np.where(ok, sigma, np.nan)
    return ks, sigma, ok


def _checked_inputs(S: np.ndarray, theta: np.ndarray, d: np.ndarray, cos_r: np.ndarray, usable: np.ndarray,
                    intensity: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """S (k, n, 3), theta, d, cos_r (k, n) as float64, after checking the shapes of :func:`fit_specular`."""
    S = np.asarray(S, np.float64)
    theta = np.asarray(theta, np.float64)
    if theta.ndim != 2 or S.shape != theta.shape + (3,):
        raise ValueError(f"fit_specular: S must be (k, n, 3) and theta (k, n), got {S.shape} and {theta.shape}")
    for name, a in (("d", d), ("cos_r", cos_r), ("usable", usable)):
        if np.shape(a) != theta.shape:
            raise ValueError(f"fit_specular: {name} must be {theta.shape} like theta, got {np.shape(a)}")
    if not intensity > 0:
        raise ValueError(f"fit_specular: light intensity must be positive, got {intensity}")
    return S, theta, np.asarray(d, np.float64), np.asarray(cos_r, np.float64)


def _sigma_fit(x: np.ndarray, y: np.ndarray, w: np.ndarray, use: np.ndarray, min_spread_deg: float,
               sigma_max: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centred weighted line fit of ``y = log z_sum`` against ``x = theta^2`` (k, n), per pixel.

    Returns ``b = 1 / (2 sigma^2)``, sigma (radians) and ok (n,) bool: at least two
    observations, a spread of theta of at least ``min_spread_deg`` and ``0 < sigma <= sigma_max``.
    """
    n = x.shape[1]
    count = use.sum(0)
    sw = w.sum(0)
    xm = (w * x).sum(0) / sw
    ym = (w * y).sum(0) / sw
    dx = np.where(use, x - xm, 0.0)
    sxx = (w * dx * dx).sum(0)
    sxy = (w * dx * (y - ym)).sum(0)
    b = -sxy / sxx                                                  # 1 / (2 sigma^2)
    xmax = np.where(use, x, -np.inf).max(0) if len(x) else np.full(n, -np.inf)
    xmin = np.where(use, x, np.inf).min(0) if len(x) else np.full(n, np.inf)
    spread = np.sqrt(np.maximum(xmax - xmin, 0.0))
    ok = (count >= 2) & (spread >= np.deg2rad(min_spread_deg)) & np.isfinite(b) & (b > 0)
    sigma = np.sqrt(0.5 / np.where(ok, b, 1.0))
    ok &= sigma <= sigma_max
    return b, sigma, ok


def _lobe(theta: np.ndarray, d: np.ndarray, cos_r: np.ndarray, ks: np.ndarray, sigma: np.ndarray,
          intensity: float) -> np.ndarray:
    """(k, n) the fitted lobe ``ks`` (n, 3), ``sigma`` (n,) at the observations, summed over channels."""
    g = np.exp(-np.square(theta) / (2.0 * np.square(sigma)[None]))
    return float(intensity) / np.square(d) / cos_r * g * np.sum(ks, axis=-1)[None]


def lobe_significant(diffuse: np.ndarray, theta: np.ndarray, d: np.ndarray, cos_r: np.ndarray, strong: np.ndarray,
                     ks: np.ndarray, sigma: np.ndarray, intensity: float, *,
                     min_share: float = MIN_LOBE_SHARE) -> np.ndarray:
    """(n,) bool: the fitted lobe reaches ``min_share`` of the diffuse prediction at a strong observation.

    Parameters
    ----------
    diffuse : (k, n) the diffuse prediction summed over channels (value minus S).
    theta, d, cos_r : (k, n) as in :func:`fit_specular`; strong : (k, n) bool, the usable
        strong-specular observations.  ks (n, 3), sigma (n,): its result (NaN: no fit).

    A lobe below that is not told from an error of the diffuse prediction (albedo,
    interreflection, normals), which the fit reads as a faint broad lobe.
    """
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        lobe = _lobe(theta, d, cos_r, ks, sigma, intensity)
        share = np.where(strong & (diffuse > 0), lobe / np.where(diffuse > 0, diffuse, 1.0), 0.0)
    peak = np.nan_to_num(share).max(axis=0) if share.shape[0] else np.zeros(share.shape[1])
    return peak >= min_share


def lobe_consistent(residual: np.ndarray, diffuse: np.ndarray, theta: np.ndarray, d: np.ndarray, cos_r: np.ndarray,
                    usable: np.ndarray, ks: np.ndarray, sigma: np.ndarray, intensity: float, *,
                    min_share: float = MIN_LOBE_SHARE, shown: float = MIN_SHOWN_SHARE) -> np.ndarray:
    """(n,) bool: no usable observation refutes the fitted lobe.

    The fit reads only the observations with a positive residual: two noisy ones in a lobe's
    far tail extrapolate to a narrow lobe of any height (a matte Mitsuba bowl: Ks 0.47 from
    residuals of 0.1 % at 16-18 degrees, where its observation at 2 degrees showed none).  An
    observation refutes the lobe when its residual falls short of the lobe predicted there by
    more than ``min_share`` of the diffuse prediction and more than ``1 - shown`` of the lobe.

    Parameters
    ----------
    residual, diffuse : (k, n) the residual S and the diffuse prediction, summed over channels.
    theta, d, cos_r, usable : (k, n) as in :func:`fit_specular`.  ks (n, 3), sigma (n,): its result.
    """
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        lobe = _lobe(theta, d, cos_r, ks, sigma, intensity)
        short = lobe - residual
        refutes = (usable & np.isfinite(short) & (short > min_share * np.maximum(diffuse, 0.0))
                   & (short > (1.0 - shown) * lobe))
    return ~refutes.any(axis=0)
