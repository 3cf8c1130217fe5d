"""What each light shows of the object: per-pixel light geometry, patch observations, the conventional albedo."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.estimation.classify import Classification
from core.scene import SessionGeometry
from core.scene.rangemesh import bent_quads


@dataclass
class LightGeometry:
    """Per-pixel geometry of one light in its own column positions.

    Attributes
    ----------
    cos_i : (H, W) float64, N.L (NaN where no normal).
    d : (H, W) float64 mm, distance to the light.
    h : (H, W) float64, direct irradiance ``I max(0, N.L) / d^2``, 0 where shadowed.
    """

    cos_i: np.ndarray
    d: np.ndarray
    h: np.ndarray


def light_geometry(geom: SessionGeometry, light: int, shadowed: np.ndarray) -> LightGeometry:
    """Direct irradiance of every pixel from ``light`` at its column's position.

    Parameters
    ----------
    shadowed : (H, W) bool, the cast shadows (from the classification).
    """
    lvec, d = geom.rig.light_vectors(geom.points, light)
    cos = np.einsum("hwi,hwi->hw", geom.normals, lvec)
    with np.errstate(invalid="ignore"):
        h = np.where((cos > 0) & ~shadowed, geom.rig.light_intensity * cos / np.square(d), 0.0)
    return LightGeometry(cos, d, np.nan_to_num(h))


def combine_over_lights(values: np.ndarray, score: np.ndarray, combine: str) -> np.ndarray:
    """Combine (k, n, 3) estimates (NaN: unusable) over the first axis.

    ``least-specular`` takes the one with the highest ``score`` (k, n);
    ``median`` the per-channel median of the usable ones.
    """
    ok = np.isfinite(values).all(-1)
    if values.shape[0] == 0:
        return np.full(values.shape[1:], np.nan)
    if combine == "median":
        out = np.full(values.shape[1:], np.nan)
        any_ok = ok.any(0)
        with np.errstate(invalid="ignore"):
            out[any_ok] = np.nanmedian(np.where(ok[..., None], values, np.nan)[:, any_ok], axis=0)
        return out
    s = np.where(ok, score, -np.inf)
    best = np.argmax(s, axis=0)
    out = np.take_along_axis(values, best[None, :, None], axis=0)[0]
    out[~ok.any(0)] = np.nan
    return out


def conventional(textures: np.ndarray, lg: list[LightGeometry], cls: Classification,
                 combine: str = "brightest") -> np.ndarray:
    """Conventional albedo ``pi v / (I cos theta_i / d^2)`` from P_diff observations.

    Parameters
    ----------
    textures : (k, H, W, 3) float pixel values.
    lg : k per-light geometries.

    Returns
    -------
    (H, W, 3) float64; NaN where no P_diff observation exists.
    """
    k = textures.shape[0]
    h, w = cls.diffuse.shape[1:]
    est = np.full((k, h * w, 3), np.nan)
    for i in range(k):
        ok = (cls.diffuse[i] & (lg[i].h > 0)).ravel()
        est[i, ok] = np.pi * textures[i].reshape(-1, 3)[ok] / lg[i].h.ravel()[ok, None]
    if combine == "least-specular":
        score = np.nan_to_num(cls.theta_deg.reshape(k, -1), nan=-1.0)
    else:
        score = np.stack([g.h.ravel() for g in lg]) if k else np.zeros((0, h * w))
    return combine_over_lights(est, score, combine).reshape(h, w, 3)


def patch_observations(geom: SessionGeometry, textures: np.ndarray, lg: list[LightGeometry],
                        cls: Classification, combine: str
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per light and patch: observed B (k, P, 3), H^obs (k, P), usable (k, P), score (k, P), trusted (k, P).

    ``usable``: the four corners are P_diff and lit.  ``trusted``: no corner
    is P_spec or saturated (its value is diffuse radiosity) and the patch does
    not straddle a crease (its plane within 30 degrees of every corner's
    normal; beyond the paper: the refinement predicts such a neighbour's
    radiosity instead, near the Mitsuba folds' crease -0.81 -> -0.49 % sheet,
    -1.18 -> -0.75 % board).  ``score``
    ranks usable observations: the smallest corner theta for
    ``least-specular``, the smallest corner direct irradiance otherwise.
    """
    k = textures.shape[0]
    pp = geom.patch_pixels
    P = geom.n_patches
    b_obs = np.empty((k, P, 3))
    h_obs = np.empty((k, P))
    usable = np.empty((k, P), bool)
    trusted = np.empty((k, P), bool)
    score = np.empty((k, P))
    # a patch across a crease (its plane far from a corner's normal) has no radiosity of its own plane
    bent = bent_quads(geom.points.reshape(-1, 3)[pp], geom.normals.reshape(-1, 3)[pp])
    for i in range(k):
        h = lg[i].h.ravel()[pp]
        b_obs[i] = np.pi * textures[i].reshape(-1, 3)[pp].mean(axis=1)
        h_obs[i] = h.mean(axis=1)
        usable[i] = cls.diffuse[i].ravel()[pp].all(axis=1) & (h > 0).all(axis=1)
        trusted[i] = ~(cls.specular[i] | cls.saturated[i]).ravel()[pp].any(axis=1) & ~bent
        if combine == "least-specular":
            score[i] = np.nan_to_num(cls.theta_deg[i].ravel()[pp], nan=-1.0).min(axis=1)
        else:
            score[i] = h.min(axis=1)
    return np.nan_to_num(b_obs), h_obs, usable, score, trusted
