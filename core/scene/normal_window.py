"""The window of the quadratic normal fit, chosen from the range scan's own noise.

The fit (:func:`core.scene.normals.quadratic_normals`) is a fixed linear filter of the window's
points, so the normals' angular noise is known in closed form from the range noise sigma (mm) and
the pixel pitches.  :func:`choose_window` estimates sigma from the residuals of complete 3 x 3
fits (a robust median over a sample of the image) and takes the smallest window of
:data:`WINDOWS`, from docs/method.md's 5 up, whose normal noise stays below :data:`TARGET_DEG`.
docs/selection.md, "Range noise: the normal window is chosen from the scan".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.scene.normals import pitches
from core.scene.window_fit import monomials, offsets

#: windows tried, smallest first (docs/method.md's default is the smallest)
WINDOWS = (5, 7, 9, 11, 13)
#: normal noise (degrees) a chosen window stays below; measured: 0.6 deg or less keeps the
#: selections at their noise-free light counts (docs/selection.md)
TARGET_DEG = 0.5


@dataclass(frozen=True)
class WindowChoice:
    """The window picked and why.

    Attributes
    ----------
    w : odd window size, pixels.
    range_noise_mm : estimated std of the range noise, mm.
    normal_noise_deg : predicted angular noise of the normals with ``w``, degrees.
    """

    w: int
    range_noise_mm: float
    normal_noise_deg: float


def _filters(w: int) -> tuple[float, float]:
    """Norms of the least-squares d/du and d/dv filters of the complete ``w x w`` quadratic fit."""
    u, v = offsets(w)
    mono = monomials(u, v)
    lsq = np.linalg.solve(mono.T @ mono, mono.T)              # (6, w*w)
    return float(np.linalg.norm(lsq[1])), float(np.linalg.norm(lsq[2]))


def range_noise_mm(points: np.ndarray, *, wrap: bool = True, samples: int = 20000, w: int = 3) -> float:
    """Std (mm) of the range noise, from the residuals of complete ``w x w`` quadratic fits.

    Parameters
    ----------
    points : (H, W, 3) float, mm; NaN where invalid.
    wrap : columns are periodic.
    samples : about this many window centres on a regular grid are fitted (the
        estimate is a median; a sample of the image gives it to a few per cent).
    w : window of the fits.  The smallest, 3, keeps the surface's own misfit
        out (it grows as the window's size cubed; docs/selection.md).

    Returns
    -------
    Noise along the camera ray is one-dimensional, so a window's squared
    residual lengths sum to sigma^2 chi^2 with k = m - 6 degrees of freedom
    (m = w^2 points, 6 coefficients): sigma is the median over the sampled
    complete windows of the residual sum, over the median of chi^2_k, square
    root.  0 when no window is complete.
    """
    pts = np.asarray(points, dtype=np.float64)
    h, wd = pts.shape[:2]
    step = max(1, int(np.sqrt(h * wd / max(samples, 1))))
    r0 = w // 2
    gr, gc = np.meshgrid(np.arange(r0, h - r0, step), np.arange(0 if wrap else r0, wd if wrap else wd - r0, step),
                         indexing="ij")
    rows, cols = gr.ravel(), gc.ravel()
    u, v = offsets(w)
    mono = monomials(u, v)
    m = len(u)
    cc = (cols[:, None] + u[None, :].astype(int)) % wd         # (n, m); without wrap the margin keeps it inside
    rr = rows[:, None] + v[None, :].astype(int)
    r = pts[rr, cc] - pts[rows, cols][:, None, :]             # (n, m, 3)
    full = np.all(np.isfinite(r[..., 0]), axis=1)
    if not np.any(full):
        return 0.0
    r = r[full]
    lsq = np.linalg.solve(mono.T @ mono, mono.T)
    resid = r - np.matmul(mono, np.matmul(lsq, r))
    ss = np.sum(resid ** 2, axis=(1, 2))                      # (n,) residual sum of each window
    # the median of chi^2_k is 2 P^-1(k/2, 1/2) (what scipy.stats.chi2.median computes; importing
    # scipy.stats takes about a second, scipy.special a fifth of it)
    from scipy.special import gammaincinv
    return float(np.sqrt(np.median(ss) / (2.0 * gammaincinv((m - 6) / 2.0, 0.5))))


def normal_noise_deg(sigma_mm: float, pitch_u: float, pitch_v: float, w: int) -> float:
    """Predicted angular noise (degrees) of the ``w x w`` fit's normals for range noise ``sigma_mm``."""
    if pitch_u <= 0 or pitch_v <= 0:
        return 0.0
    au, av = _filters(w)
    return float(np.degrees(np.hypot(sigma_mm * au / pitch_u, sigma_mm * av / pitch_v)))


def choose_window(points: np.ndarray, *, wrap: bool = True, target_deg: float = TARGET_DEG) -> WindowChoice:
    """The smallest window of :data:`WINDOWS` whose normals stay below ``target_deg`` of noise.

    Parameters
    ----------
    points : (H, W, 3) float, mm; NaN where invalid.
    wrap : columns are periodic.
    target_deg : the angular noise allowed, degrees.
    """
    sigma = range_noise_mm(points, wrap=wrap)
    pu, pv = pitches(points, wrap=wrap)
    for w in WINDOWS:
        noise = normal_noise_deg(sigma, pu, pv, w)
        if noise <= target_deg:
            return WindowChoice(w, sigma, noise)
    return WindowChoice(WINDOWS[-1], sigma, normal_noise_deg(sigma, pu, pv, WINDOWS[-1]))
