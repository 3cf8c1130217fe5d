"""Crease-aware quadratic fits: each pixel takes the best-fitting ``w x w`` window that contains it.

Near a crease (a discontinuity of the first derivative) the pixel's centred window straddles it and
no quadratic fits; a window on one side does, so the pixel gets its own face's normal instead of a
blend.  An off-centre window wins only where the centred one misfits beyond the range noise, and
it removes most of that misfit (:data:`CREASE_RATIO`): on smooth noisy surfaces the centred fit,
the least noisy, is kept.  On a noisy scan, :func:`hidden_crease` marks the pixels whose normal the
range does not give.  docs/estimation.md, "Normals at creases" and "Range noise".
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from core.scene.window_fit import (
    column_offsets,
    fit_window,
    in_threads,
    jump_limit,
    members,
    monomials,
    offsets,
    orient,
    shifted,
)

#: an off-centre window must leave less than this share of the centred window's misfit (the
#: mean squared residual beyond the range noise's)
CREASE_RATIO = 0.3
#: and the centred window's misfit must exceed this many standard deviations of the noise's own
#: mean squared residual (noise_var * sqrt(2 / dof)): a noisy smooth surface keeps its centred fits
MISFIT_SIGMAS = 3.0
#: window members (pixels x offsets) the crease-aware fit holds at once; larger images go in row bands
CREASE_BUDGET = 3_000_000
#: on a noisy scan a pixel's normal is ambiguous where the fitted quadratic's normal turns by more than
#: this (degrees) across the pixel ...
AMBIGUOUS_DEG = 20.0
#: ... and by more than this many times the median turn along its row or its column, whichever is less
#: (over 3 windows' width): a crease the noise hides, not a curved surface sampled coarsely
AMBIGUOUS_CONTRAST = 3.0


def crease_aware_fit(pts: np.ndarray, cam: np.ndarray, w: int, min_valid: int, wrap: bool,
                     jump_mm: tuple[float, float] | None, noise_mm: float = 0.0) -> np.ndarray:
    """(H, W, 7): unit normals, the fitted point's offset from the measured one (mm), NaN where none;
    then 1.0 where the pixel's normal is ambiguous (:func:`hidden_crease`, of the whole image; on a
    noisy scan only), else 0.0.

    ``noise_mm``: std of the range noise along the rays.  A pixel's result depends on the
    windows centred within ``w // 2`` of it, which reach ``w // 2`` further: each band of rows
    is computed with that many rows of context either side (rows do not wrap), so the bands give
    exactly the whole image's result.
    """
    h, wd = pts.shape[:2]
    fit = in_threads(lambda band: _band(band, cam, w, min_valid, wrap, jump_mm, noise_mm), pts,
                     2 * (w // 2), min_bands=-(-h * wd * w * w // CREASE_BUDGET))
    # the turn is each pixel's own; its medians along the columns reach beyond a band's context
    fit[..., 6] = hidden_crease(fit[..., 6], w, wrap) if noise_mm > 0 else 0.0
    return fit


def _band(pts: np.ndarray, cam: np.ndarray, w: int, min_valid: int, wrap: bool,
          jump_mm: tuple[float, float] | None, noise_mm: float) -> np.ndarray:
    """Every pixel's own quadratic, then the best-fitting window containing each pixel: (H, W, 7) normals,
    offsets and the quadratic's turn across the pixel (:func:`turn_deg`; NaN without noise)."""
    h, wd = pts.shape[:2]
    centre_ok = ~np.isnan(pts[..., 0])
    u, v = offsets(w)
    cols = column_offsets(cam, u, wrap)                       # (m, W) where the columns are uneven
    mono = monomials(u, v) if cols is None else monomials(cols.T, v)      # (m, 6) or (W, m, 6)
    rel = np.stack([shifted(pts, int(du), int(dv), wrap=wrap) - pts for du, dv in zip(u, v, strict=True)], axis=2)
    ok = np.stack([members(rel[:, :, k], jump_mm, du, dv)
                   for k, (du, dv) in enumerate(zip(u, v, strict=True))], axis=2)
    count = ok.sum(axis=2)
    rel = np.where(ok[..., None], rel, 0.0)
    coefs = np.full((h, wd, 6, 3), np.nan)                   # quadratic of each pixel's own window
    full = centre_ok & (count == len(u))
    mono_t = np.swapaxes(mono, -1, -2)
    lsq = np.linalg.solve(mono_t @ mono, mono_t)              # (6, m) or (W, 6, m)
    col = np.broadcast_to(np.arange(wd), (h, wd))
    if cols is None:
        coefs[full] = np.matmul(lsq, rel[full])               # (n, 6, 3)
    else:                                                     # each column's own lsq, without an (n, 6, m) stack
        coefs[full] = np.einsum("wam,hwmc->hwac", lsq, rel)[full]
    part = centre_ok & ~full & (count >= min_valid)
    if np.any(part):
        coefs[part] = fit_window(ok[part].astype(np.float64), rel[part], mono if cols is None else mono[col[part]])
    xu, xv, off, sec = _least_residual_window(coefs, rel, ok, count, mono, pts, (u, v, cols), wrap, jump_mm,
                                              noise_mm)
    turn = turn_deg(xu, xv, sec) if noise_mm > 0 else np.full((h, wd), np.nan)
    return np.concatenate([orient(xu, xv, pts, cam), off, turn[..., None]], axis=-1)


def _switch_threshold(resid: np.ndarray, dof: np.ndarray, noise_var: float) -> np.ndarray:
    """(H, W) the mean squared residual an off-centre window must stay below; inf where no centred fit.

    ``resid`` (H, W): the centred windows' mean squared residuals, ``dof`` their degrees of
    freedom.  Without noise: ``CREASE_RATIO * resid``.
    """
    excess = resid - noise_var
    with np.errstate(invalid="ignore"):
        misfit = excess > MISFIT_SIGMAS * noise_var * np.sqrt(2.0 / np.maximum(dof, 1))
    return np.where(np.isfinite(resid), np.where(misfit, noise_var + CREASE_RATIO * excess, -np.inf), np.inf)


def _least_residual_window(coefs: np.ndarray, rel: np.ndarray, ok: np.ndarray, count: np.ndarray,
                           mono: np.ndarray, pts: np.ndarray, window: tuple, wrap: bool,
                           jump_mm: tuple[float, float] | None, noise_mm: float
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Derivatives and fitted point at each pixel from the best-fitting window containing it.

    Parameters
    ----------
    coefs : (H, W, 6, 3) quadratic coefficients of every pixel's centred window (NaN: none).
    rel, ok, count : the windows' relative coordinates (H, W, m, 3), members (H, W, m), sizes (H, W).
    mono : (m, 6) monomials of the window offsets, or (W, m, 6) each column's (uneven columns).
    window : ``(u, v, cols)``, the window's offsets (m,) each and, for uneven columns, the offsets along
        the row as each column's window measures them (m, W) in mean steps (:func:`column_offsets`), else None.
    jump_mm : a window centred farther than this per column and per row step of offset
        (:func:`core.scene.window_fit.jump_limit`) is across a discontinuity.
    noise_mm : std of the range noise, mm.

    Returns
    -------
    dX/du, dX/dv : (H, W, 3) each; the fitted point minus the measured one (H, W, 3) mm; the taken
    quadratic's coefficients of u^2, uv, v^2 (H, W, 3, 3).
    """
    fitted = np.matmul(mono, np.nan_to_num(coefs))            # (H, W, m, 3)
    sq = np.where(ok, np.square(rel - fitted).sum(-1), 0.0).sum(-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        resid = np.where(np.isfinite(coefs[..., 0, 0]) & (count > 6), sq / np.maximum(count - 6, 1), np.nan)
    # an off-centre window must fit clearly better than the centred one: with range noise
    # the least of 25 residuals is always a little smaller, and the derivative of a
    # quadratic at its window's edge is noisier than at its centre
    best = _switch_threshold(resid, count - 6, float(noise_mm) ** 2)
    xu, xv, off = coefs[..., 1, :].copy(), coefs[..., 2, :].copy(), coefs[..., 0, :].copy()
    sec = coefs[..., 3:, :].copy()
    u, v, cols = window
    for k, (du, dv) in enumerate(zip(u.astype(int), v.astype(int), strict=True)):
        if du == 0 and dv == 0:
            continue
        ud = np.full(pts.shape[:2], float(du)) if cols is None else np.broadcast_to(cols[k], pts.shape[:2])
        c = shifted(coefs, du, dv, wrap=wrap)                  # window centred at (h + dv, k + du)
        r = shifted(resid, du, dv, wrap=wrap)
        better = r < best
        if jump_mm is not None:
            with np.errstate(invalid="ignore"):
                near = (np.linalg.norm(shifted(pts, du, dv, wrap=wrap) - pts, axis=-1)
                        <= jump_limit(jump_mm, du, dv))
            better &= near
        if not np.any(better):
            continue
        cb = c[better]                                         # (n, 6, 3); the pixel is at offset (-du, -dv)
        a = ud[better][:, None]                                # du, or the column's offset in mean steps
        xu[better] = cb[:, 1] - 2.0 * a * cb[:, 3] - dv * cb[:, 4]
        xv[better] = cb[:, 2] - a * cb[:, 4] - 2.0 * dv * cb[:, 5]
        sec[better] = cb[:, 3:]
        # the window's centre point lies at rel[k] from the pixel; the fit there is relative to it
        off[better] = (rel[better, k] + cb[:, 0] - a * cb[:, 1] - dv * cb[:, 2]
                       + a * a * cb[:, 3] + a * dv * cb[:, 4] + dv * dv * cb[:, 5])
        best[better] = r[better]
    return xu, xv, off, sec


def turn_deg(xu: np.ndarray, xv: np.ndarray, sec: np.ndarray) -> np.ndarray:
    """(H, W) degrees the fitted quadratic's normal turns across the pixel (from half a pixel before
    it to half a pixel after, along the row or the column, the larger); NaN where none.

    ``xu``, ``xv`` (H, W, 3): the tangents at the pixel; ``sec`` (H, W, 3, 3): the quadratic's
    coefficients of u^2, uv, v^2.
    """
    def normal(du: float, dv: float) -> np.ndarray:
        n = np.cross(xu + 2.0 * du * sec[..., 0, :] + dv * sec[..., 1, :],
                     xv + du * sec[..., 1, :] + 2.0 * dv * sec[..., 2, :])
        with np.errstate(invalid="ignore", divide="ignore"):
            return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.degrees(np.arccos(np.clip(np.einsum("...i,...i->...", a, b), -1.0, 1.0)))

    with np.errstate(invalid="ignore"):
        return np.fmax(angle(normal(-0.5, 0.0), normal(0.5, 0.0)), angle(normal(0.0, -0.5), normal(0.0, 0.5)))


def hidden_crease(turn: np.ndarray, w: int, wrap: bool) -> np.ndarray:
    """(H, W) bool: pixels of a noisy scan whose normal the range does not give.

    Near the axis the columns lie 0.6 mm apart across a fold's crease, and with 0.1-0.3 mm of noise
    the crease's misfit in a window is within the noise's: the centred window, a blend of both
    faces, is kept, and its quadratic bends sharply at the crease line.  The path tracer's sample
    there shows one face, so the diffuse prediction misses by 14-70 % and the specular fit reads a
    broad lobe.  Such a pixel turns by more than :data:`AMBIGUOUS_DEG` (:func:`turn_deg`) and by more
    than :data:`AMBIGUOUS_CONTRAST` times the median turn along its row or column (a coarsely
    sampled curved surface turns as much all around).
    """
    t = np.where(np.isfinite(turn), turn, np.inf)          # no surface: no evidence of a contrast
    size = 3 * w
    along_row = ndimage.median_filter(t, size=(1, size), mode="wrap" if wrap else "constant", cval=np.inf)
    along_col = ndimage.median_filter(t, size=(size, 1), mode="constant", cval=np.inf)
    return np.isfinite(t) & (t > AMBIGUOUS_DEG) & (t > AMBIGUOUS_CONTRAST * np.minimum(along_row, along_col))
