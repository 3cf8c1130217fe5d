"""Filling Ks and sigma where they could not be estimated directly.

Where strong specular reflection was seen fewer than twice (or the fit was
rejected), METHOD.md asks for linear interpolation from the directly
estimated pixels in a w x w window, and where the window holds none, linear
interpolation along the image row, wrapping around 360 degrees.

Window (status 2).  Over the directly estimated pixels in the w x w window
around the pixel (columns wrap around, rows are clipped at the top and
bottom of the image), each quantity (Ks R, G, B and sigma) is fitted by a
least-squares plane ``f = a + b du + c dv`` in the pixel offsets (du columns,
dv rows) and evaluated at the centre (``a``).  The window's moment sums are
accumulated over its w^2 offsets with shifted whole-image arrays, and the
3 x 3 normal equations are solved for all pixels at once.  When the
estimated pixels are collinear (one or two pixels, or a single row or
column: the moment matrix is singular; its determinant is an integer, so the
test ``det < 0.5`` is exact) the plane is not determined and their mean is
used.  A plane reproduces a linear field exactly.  With ``clamp`` (default)
the plane's value is limited to the range of the window's estimated values:
inside their convex hull a linear field already lies in that range, so
nothing changes there, but extrapolating a noisy plane beyond the hull
cannot run away (or below zero).

Row scan (status 3).  A pixel whose window holds no estimate takes the
linear interpolation, by column distance, between the nearest directly
estimated pixels to its left and right in its own row, wrapping around the
image edge (a row with a single estimate gives that value everywhere).  The
neighbours are found for all pixels at once on the row laid out three times
(``np.maximum.accumulate`` of estimated column indices from the left, and
``np.minimum.accumulate`` from the right).

Status codes (``SESSION_FORMAT.md``): 0 no surface (``valid`` False; values
NaN), 1 estimated directly, 2 interpolated in the window, 3 interpolated by
horizontal scan, 4 not estimated (no estimate anywhere in the row; values
NaN).
"""

from __future__ import annotations

import numpy as np

NO_SURFACE, ESTIMATED, WINDOW, ROW_SCAN, NOT_ESTIMATED = 0, 1, 2, 3, 4


def _row_shift(a: np.ndarray, dr: int) -> np.ndarray:
    """``out[r] = a[r + dr]``, zero (False) where ``r + dr`` leaves the image."""
    out = np.zeros_like(a)
    h = a.shape[0]
    if dr >= 0:
        out[:h - dr] = a[dr:]
    else:
        out[-dr:] = a[:h + dr]
    return out


def _shift(a: np.ndarray, dr: int, dc: int) -> np.ndarray:
    """``out[r, c] = a[r + dr, (c + dc) mod W]``; rows clipped (zero), columns wrapped."""
    return _row_shift(np.roll(a, -dc, axis=1), dr)


def window_fill(values: np.ndarray, estimated: np.ndarray, w: int = 5, *, clamp: bool = True,
                ) -> tuple[np.ndarray, np.ndarray]:
    """Plane-fit interpolation of ``values`` from estimated pixels in a w x w window.

    Parameters
    ----------
    values : (H, W, m) float, the quantities to interpolate (read only where ``estimated``).
    estimated : (H, W) bool, pixels with a direct estimate.
    w : odd window size, pixels.
    clamp : limit the plane's value to the range of the window's estimates (keyword only).

    Returns
    -------
    filled : (H, W, m) float64, the window interpolation; NaN where the window holds no estimate.
    count : (H, W) int, estimated pixels in the window (the centre included).
    """
    if w < 1 or w % 2 == 0:
        raise ValueError(f"window size must be a positive odd number of pixels, got {w}")
    est = np.asarray(estimated, bool)
    h, wd, m = values.shape
    f = np.where(est[..., None], np.asarray(values, np.float64), 0.0)
    r = w // 2
    # moment sums: n, su, sv, suu, suv, svv; value sums sf, sfu, sfv (each (H, W, m))
    n = np.zeros((h, wd))
    su, sv, suu, suv, svv = (np.zeros((h, wd)) for _ in range(5))
    sf, sfu, sfv = (np.zeros((h, wd, m)) for _ in range(3))
    lo = np.full((h, wd, m), np.inf)
    hi = np.full((h, wd, m), -np.inf)
    for dv in range(-r, r + 1):
        for du in range(-r, r + 1):
            e = _shift(est, dv, du).astype(np.float64)
            fv = _shift(f, dv, du)
            n += e
            su += du * e
            sv += dv * e
            suu += du * du * e
            suv += du * dv * e
            svv += dv * dv * e
            sf += fv
            sfu += du * fv
            sfv += dv * fv
            has = e[..., None] > 0
            lo = np.where(has, np.minimum(lo, fv), lo)
            hi = np.where(has, np.maximum(hi, fv), hi)
    count = n.astype(np.int64)
    out = np.full((h, wd, m), np.nan)
    some = count > 0
    out[some] = sf[some] / n[some, None]                           # the mean (degenerate windows)
    mat = np.stack([np.stack([n, su, sv], -1), np.stack([su, suu, suv], -1),
                    np.stack([sv, suv, svv], -1)], -2)              # (H, W, 3, 3)
    det = np.linalg.det(mat)
    plane = some & (det >= 0.5)
    if plane.any():
        rhs = np.stack([sf[plane], sfu[plane], sfv[plane]], 1)      # (p, 3, m)
        coef = np.linalg.solve(mat[plane], rhs)                     # (p, 3, m)
        out[plane] = coef[:, 0, :]
    if clamp:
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
    row_has = est.any(1)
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
        win, count = window_fill(vals, est, w, clamp=clamp)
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
