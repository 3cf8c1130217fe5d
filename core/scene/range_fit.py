"""The range scan as the estimation sees it: normals, and points with the range noise smoothed along their rays.

A rangefinder's noise lies along its rays.  On a flat face 0.1 mm of it tilts neighbouring
quads of a 2-3 mm mesh against each other, so they see each other: the form factors then hold
interreflection a flat face does not have, and the estimate removes it (the Mitsuba fold with
its crease behind the axis, 0.1 mm of noise added: -1.3 % albedo on its convex side, -2.0 % at
20-40 mm from the crease).  :func:`fit_range` measures the noise
(:func:`core.scene.normal_window.range_noise_mm`); above :data:`MIN_NOISE_MM` each point moves
along its own camera ray onto the quadratic the normal fit found for it (the Yokoya-Levine
window's smoothing of the same points), so a pixel keeps its ray and the mesh the fitted
surface.  Below it the range is taken as exact and nothing moves.  docs/estimation.md, "Range noise".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.scene.normal_window import range_noise_mm
from core.scene.normals import quadratic_fit

#: range noise (std along the rays, mm) below which the range is taken as exact.  The reading is the
#: residual of 3 x 3 quadratics, so a coarse scan's own misfit reads as noise too: the simulator's
#: exact V-fold, duck and vase read 0.026 / 0.019 / 0.013 mm at 96 x 48, 0.011 / 0.008 / 0.006 at
#: 128 x 64, 0.001 at 256 x 128; the Mitsuba references 0.0005; a rangefinder's noise is 0.05-0.3 mm
MIN_NOISE_MM = 0.05
#: a point the fit would move further along its ray than this many noise stds keeps its measured
#: place: that is the quadratic's misfit (a crease it rounds, a silhouette), not noise
MAX_SHIFT_SIGMAS = 4.0
#: rays closer than this cosine to grazing the fitted surface keep their measured point
MIN_RAY_COS = 0.1


@dataclass(frozen=True)
class RangeFit:
    """The fitted range scan.

    Attributes
    ----------
    points : (H, W, 3) float64 mm, the points the estimation uses; NaN where invalid.
    normals : (H, W, 3) float64 unit normals towards the camera; NaN where none.
    noise_mm : the range noise measured (std along the rays, mm).
    shift_mm : (H, W) float64, how far each point moved along its ray (0 where it did not).
    ambiguous : (H, W) bool, pixels whose normal the noisy range does not give (a crease the noise
        hides; :mod:`core.scene.crease_fit`): a lobe fitted there is not taken as measured.  All
        False on an exact scan.
    """

    points: np.ndarray
    normals: np.ndarray
    noise_mm: float
    shift_mm: np.ndarray
    ambiguous: np.ndarray

    @property
    def smoothed(self) -> bool:
        """The noise is at least :data:`MIN_NOISE_MM`: the points moved and the crease windows allowed for it."""
        return self.noise_mm >= MIN_NOISE_MM


def fit_range(points: np.ndarray, camera_world: np.ndarray, w: int, *, wrap: bool = True,
              crease_aware: bool = True) -> RangeFit:
    """Normals of the ``w x w`` quadratic fit, and the points moved along their rays onto it where the range is noisy.

    Parameters
    ----------
    points : (H, W, 3) float mm, the measured range; NaN where invalid.
    camera_world : (W, 3) float mm, the camera of every column.
    w : odd window of the fit.
    """
    pts = np.asarray(points, dtype=np.float64)
    cam = np.asarray(camera_world, dtype=np.float64)
    measured = range_noise_mm(pts, wrap=wrap)
    noise = measured if measured >= MIN_NOISE_MM else 0.0
    normals, offsets, ambiguous = quadratic_fit(pts, cam, w, wrap=wrap, crease_aware=crease_aware, noise_mm=noise)
    shift = np.zeros(pts.shape[:2])
    if noise == 0.0:
        return RangeFit(pts, normals, measured, shift, ambiguous)
    ray = pts - cam[None]
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    cos = np.einsum("...i,...i->...", ray, normals)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.einsum("...i,...i->...", offsets, normals) / cos      # the ray meets the fitted plane
        keep = np.isfinite(t) & (np.abs(cos) >= MIN_RAY_COS) & (np.abs(t) <= MAX_SHIFT_SIGMAS * noise)
    shift[keep] = t[keep]
    return RangeFit(pts + shift[..., None] * ray, normals, measured, shift, ambiguous)
