"""Filling Ks and sigma where they could not be estimated directly (:func:`fill_specular`).

Maps are (H, W, 3) Ks and (H, W) sigma in the cylindrical image (columns wrap around 360 degrees,
rows do not).  Status codes (docs/session_format.md, ``specular_status.png``): 0 no surface
(NaN), 1 estimated directly, 2 interpolated in the w x w window (a least-squares plane in the
pixel offsets over the window's direct estimates, their mean where those are collinear, clamped
to their range by default), 3 interpolated along the row between the nearest direct estimates
left and right, 4 not estimated (none in the row; NaN).
docs/specular.md, "Interpolation".
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

NO_SURFACE, ESTIMATED, WINDOW, ROW_SCAN, NOT_ESTIMATED = 0, 1, 2, 3, 4


def _box(a: np.ndarray, r: int, pu: int, pv: int) -> np.ndarray:
    """``sum over |du|, |dv| <= r of du^pu dv^pv a[row + dv, (col + du) mod W]``, rows clipped (zero)."""
    ker = np.arange(-r, r + 1, dtype=np.float64)
    out = ndimage.correlate1d(a, ker ** pu, axis=1, mode="wrap")
    return ndimage.correlate1d(out, ker ** pv, axis=0, mode="constant", cval=0.0)


def window_fill(values: np.ndarray, estimated: np.ndarray, w: int = 5, *, clamp: bool = True,
                at: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Plane-fit interpolation of ``values`` from estimated pixels in a w x w window.

    Parameters
    ----------
    values : (H, W, m) float, the quantities to interpolate (read only where ``estimated``).
    estimated : (H, W) bool, pixels with a direct estimate.
    w : odd window size, pixels.
    clamp : limit the plane's value to the range of the window's estimates (keyword only).
    at : (H, W) bool, pixels where the interpolation is wanted (keyword only; default all).

    Returns
    -------
    filled : (H, W, m) float64, the window interpolation; NaN where the window holds no
        estimate or outside ``at``.
    count : (H, W) int, estimated pixels in the window (the centre included).
    """
    if w < 1 or w % 2 == 0:
        raise ValueError(f"window size must be a positive odd number of pixels, got {w}")
    est = np.asarray(estimated, bool)
    h, wd, m = values.shape
    f = np.where(est[..., None], np.asarray(values, np.float64), 0.0)
    e = est.astype(np.float64)
    r = w // 2
    # separable window moments: counts and offsets of the estimated pixels, and value sums
    n, su, sv, suu, suv, svv = (_box(e, r, pu, pv) for pu, pv in ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)))
    sf, sfu, sfv = (_box(f, r, pu, pv) for pu, pv in ((0, 0), (1, 0), (0, 1)))
    count = np.rint(n).astype(np.int64)
    out = np.full((h, wd, m), np.nan)
    some = count > 0
    if at is not None:
        some &= np.asarray(at, bool)
    out[some] = sf[some] / count[some, None]                       # the mean (degenerate windows)
    mat = np.stack([np.stack([n, su, sv], -1), np.stack([su, suu, suv], -1),
                    np.stack([sv, suv, svv], -1)], -2)[some]         # (p, 3, 3), integer valued
    mat = np.rint(mat)
    det = np.linalg.det(mat)
    plane = det >= 0.5
    if plane.any():
        rhs = np.stack([sf[some][plane], sfu[some][plane], sfv[some][plane]], 1)   # (q, 3, m)
        coef = np.linalg.solve(mat[plane], rhs)                                   # (q, 3, m)
        sub = out[some]
        sub[plane] = coef[:, 0, :]
        out[some] = sub
    if clamp and some.any():
        size = (w, w, 1)
        modes = ("constant", "wrap", "constant")
        lo = ndimage.minimum_filter(np.where(est[..., None], f, np.inf), size=size, mode=modes, cval=np.inf)
        hi = ndimage.maximum_filter(np.where(est[..., None], f, -np.inf), size=size, mode=modes, cval=-np.inf)
        out[some] = np.clip(out[some], lo[some], hi[some])
    return out, count


def row_scan_fill(values: np.ndarray, estimated: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation along each row between the nearest estimates on either side, wrapping.

    Parameters
    ----------
    values : (H, W, m) float (read only where ``estimated``).
    estimated : (H, W) bool.

    Returns
    -------
    filled : (H, W, m) float64; NaN in rows without any estimate.
    row_has : (H,) bool, the row holds at least one estimate.
    """
    est = np.asarray(estimated, bool)
    h, wd, m = values.shape
    cols = np.arange(3 * wd)                                        # column c of the copy j is c + j W
    est3 = np.tile(est, (1, 3))
    left = np.maximum.accumulate(np.where(est3, cols, -1), axis=1)[:, wd:2 * wd]
    right = np.minimum.accumulate(np.where(est3, cols, 3 * wd)[:, ::-1], axis=1)[:, ::-1][:, wd:2 * wd]
    row_has = np.any(est, axis=1)
    out = np.full((h, wd, m), np.nan)
    rows = np.nonzero(row_has)[0]
    if len(rows) == 0:
        return out, row_has
    lft, rgt = left[rows], right[rows]                              # within one W of the centre copy
    c = np.arange(wd)[None, :] + wd
    span = rgt - lft
    t = np.where(span > 0, (c - lft) / np.where(span > 0, span, 1), 0.0)
    v = np.asarray(values, np.float64)[rows]                        # (r, W, m)
    vl = np.take_along_axis(v, (lft % wd)[..., None], axis=1)
    vr = np.take_along_axis(v, (rgt % wd)[..., None], axis=1)
    out[rows] = (1.0 - t)[..., None] * vl + t[..., None] * vr
    return out, row_has


def fill_specular(ks: np.ndarray, sigma: np.ndarray, estimated: np.ndarray, valid: np.ndarray, w: int = 5,
                  *, clamp: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Complete the Ks and sigma maps by window, then row-scan interpolation.

    Parameters
    ----------
    ks : (H, W, 3) float, Ks where ``estimated``.
    sigma : (H, W) float, roughness (radians) where ``estimated``.
    estimated : (H, W) bool, directly estimated pixels (from >= 2 strong-specular
        observations); only those that are also ``valid`` with finite values count.
    valid : (H, W) bool, pixels with a surface.
    w : odd window size, pixels (default 5).
    clamp : limit window planes to the range of the window's estimates (keyword only).

    Returns
    -------
    ks : (H, W, 3) float64, NaN where status is 0 or 4.
    sigma : (H, W) float64, radians, NaN where status is 0 or 4.
    status : (H, W) uint8, 0 no surface, 1 estimated, 2 window, 3 row scan, 4 not estimated.
    """
    ks = np.asarray(ks, np.float64)
    sigma = np.asarray(sigma, np.float64)
    valid = np.asarray(valid, bool)
    h, wd = valid.shape
    if ks.shape != (h, wd, 3) or sigma.shape != (h, wd) or np.shape(estimated) != (h, wd):
        raise ValueError(f"fill_specular: ks must be (H, W, 3), sigma, estimated and valid (H, W); got "
                         f"{ks.shape}, {sigma.shape}, {np.shape(estimated)}, {valid.shape}")
    vals = np.concatenate([ks, sigma[..., None]], -1)               # (H, W, 4)
    est = np.asarray(estimated, bool) & valid & np.isfinite(vals).all(-1)
    vals = np.where(est[..., None], vals, 0.0)

    out = np.full((h, wd, 4), np.nan)
    status = np.zeros((h, wd), np.uint8)
    out[est] = vals[est]
    status[est] = ESTIMATED
    todo = valid & ~est
    if todo.any():
        win, count = window_fill(vals, est, w, clamp=clamp, at=todo)
        sel = todo & (count > 0)
        out[sel] = win[sel]
        status[sel] = WINDOW
        todo &= ~sel
    if todo.any():
        scan, row_has = row_scan_fill(vals, est)
        sel = todo & row_has[:, None]
        out[sel] = scan[sel]
        status[sel] = ROW_SCAN
        status[todo & ~row_has[:, None]] = NOT_ESTIMATED
    return out[..., :3], out[..., 3], status
