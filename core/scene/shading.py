"""The reflection model of the session contract (Torrance-Sparrow, simplified).

Per colour channel, for a point light of strength ``I`` at distance ``d``::

    value = (I / d^2) * [ (rho / pi) cos(theta_i) + Ks / cos(theta_r) * exp(-theta^2 / (2 sigma^2)) ]

with ``theta_i = angle(N, L)``, ``theta_r = angle(N, V)`` and ``theta`` the
angle between ``V`` and the mirror direction ``L' = 2 (N.L) N - L``.  Zero
where ``N.L <= 0``.  The simulator, the measurability test and relighting call
:func:`direct_radiance` and :func:`specular_angle`; the specular fit and its
prediction (:mod:`core.estimation.specular`, :mod:`core.estimation.prediction`)
use the same lobe in reduced form.  docs/method.md, "Specular reflectance and roughness".
"""

from __future__ import annotations

import numpy as np


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product over the last axis."""
    return np.einsum("...i,...i->...", a, b)


def specular_angle(normals: np.ndarray, view: np.ndarray, light: np.ndarray) -> np.ndarray:
    """theta: angle (radians) between ``V`` and the mirror direction of ``L``.

    Parameters
    ----------
    normals, view, light : (..., 3) unit vectors.

    Returns
    -------
    (...) float64 radians in [0, pi].
    """
    nl = dot(normals, light)
    mirror = 2.0 * nl[..., None] * normals - light
    return np.arccos(np.clip(dot(view, mirror), -1.0, 1.0))


def direct_radiance(normals: np.ndarray, view: np.ndarray, light: np.ndarray, dist: np.ndarray,
                    albedo: np.ndarray, ks: np.ndarray, sigma: np.ndarray, intensity: float,
                    *, specular: bool = True) -> np.ndarray:
    """Direct pixel value of the contract under one unshadowed point light.

    Parameters
    ----------
    normals, view, light : (..., 3) unit vectors (N, V, L).
    dist : (...) mm, distance to the light.
    albedo : (..., 3) diffuse albedo rho.
    ks : (..., 3) specular reflectance Ks.
    sigma : (...) roughness, radians (> 0).
    intensity : light strength times camera gain.
    specular : include the specular lobe (keyword only).

    Returns
    -------
    (..., 3) float64; zero where ``N.L <= 0`` or ``N.V <= 0``.
    """
    cos_i = dot(normals, light)
    cos_r = dot(normals, view)
    lit = (cos_i > 0) & (cos_r > 0)
    scale = np.where(lit, intensity / np.square(dist), 0.0)
    out = np.asarray(albedo, dtype=np.float64) * (np.where(lit, cos_i, 0.0) / np.pi)[..., None]
    if specular:
        theta = specular_angle(normals, view, light)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            lobe = np.where(lit, np.exp(-np.square(theta) / (2.0 * np.square(sigma))) / np.where(lit, cos_r, 1.0), 0.0)
        out = out + np.asarray(ks, dtype=np.float64) * lobe[..., None]
    return out * scale[..., None]
