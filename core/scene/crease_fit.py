"""Crease-aware quadratic fits: each pixel takes the best-fitting ``w x w`` window that contains it.

Near a crease (a discontinuity of the first derivative) the pixel's centred window straddles it and
no quadratic fits; a window on one side does, so the pixel gets its own face's normal instead of a
blend.  An off-centre window wins only where the centred one misfits beyond the range noise, and
it removes most of that misfit (:data:`CREASE_RATIO`): on smooth noisy surfaces the centred fit,
the least noisy, is kept.  docs/estimation.md, "Normals at creases".
"""

from __future__ import annotations

import numpy as np

from core.scene.window_fit import fit_window, in_threads, members, monomials, offsets, orient, shifted

#: an off-centre window must leave less than this share of the centred window's misfit (the
#: mean squared residual beyond the range noise's)
CREASE_RATIO = 0.3
#: and the centred window's misfit must exceed this many standard deviations of the noise's own
#: mean squared residual (noise_var * sqrt(2 / dof)): a noisy smooth surface keeps its centred fits
MISFIT_SIGMAS = 3.0
#: window members (pixels x offsets) the crease-aware fit holds at once; larger images go in row bands
CREASE_BUDGET = 3_000_000
#: on a noisy scan a crease pixel's face is ambiguous where two windows that contain it and fit within
#: the noise give normals further apart than this (degrees), or none fits within the noise
AMBIGUOUS_DEG = 20.0


def crease_aware_fit(pts: np.ndarray, cam: np.ndarray, w: int, min_valid: int, wrap: bool,
                     jump_mm: float | None, noise_mm: float = 0.0) -> np.ndarray:
    """(H, W, 7): unit normals, the fitted point's offset from the measured one (mm), NaN where none;
    then 1.0 where the pixel's face is ambiguous (:class:`_Ambiguity`), else 0.0.

    ``noise_mm``: std of the range noise along the rays.  A pixel's result depends on the
    windows centred within ``w // 2`` of it, which reach ``w // 2`` further: each band of rows
    is computed with that many rows of context either side (rows do not wrap), so the bands give
    exactly the whole image's result.
    """
    h, wd = pts.shape[:2]
    return in_threads(lambda band: _band(band, cam, w, min_valid, wrap, jump_mm, noise_mm), pts,
                      2 * (w // 2), min_bands=-(-h * wd * w * w // CREASE_BUDGET))


def _band(pts: np.ndarray, cam: np.ndarray, w: int, min_valid: int, wrap: bool,
          jump_mm: float | None, noise_mm: float) -> np.ndarray:
    """Every pixel's own quadratic, then the best-fitting window containing each pixel."""
    h, wd = pts.shape[:2]
    centre_ok = ~np.isnan(pts[..., 0])
    u, v = offsets(w)
    mono = monomials(u, v)                                    # (m, 6)
    rel = np.stack([shifted(pts, int(du), int(dv), wrap=wrap) - pts for du, dv in zip(u, v, strict=True)], axis=2)
    ok = np.stack([members(rel[:, :, k], jump_mm, du, dv)
                   for k, (du, dv) in enumerate(zip(u, v, strict=True))], axis=2)
    count = ok.sum(axis=2)
    rel = np.where(ok[..., None], rel, 0.0)
    coefs = np.full((h, wd, 6, 3), np.nan)                   # quadratic of each pixel's own window
    full = centre_ok & (count == len(u))
    lsq = np.linalg.solve(mono.T @ mono, mono.T)
    coefs[full] = np.matmul(lsq, rel[full])                   # (n, 6, 3)
    part = centre_ok & ~full & (count >= min_valid)
    if np.any(part):
        coefs[part] = fit_window(ok[part].astype(np.float64), rel[part], mono)
    xu, xv, off, amb = _least_residual_window(coefs, rel, ok, count, mono, pts, u, v, wrap, jump_mm, noise_mm)
    return np.concatenate([orient(xu, xv, pts, cam), off, amb[..., None].astype(np.float64)], axis=-1)


def _switch_threshold(resid: np.ndarray, dof: np.ndarray, noise_var: float) -> np.ndarray:
    """(H, W) the mean squared residual an off-centre window must stay below; inf where no centred fit.

    ``resid`` (H, W): the centred windows' mean squared residuals, ``dof`` their degrees of
    freedom.  Without noise: ``CREASE_RATIO * resid``.
    """
    excess = resid - noise_var
    with np.errstate(invalid="ignore"):
        misfit = excess > MISFIT_SIGMAS * noise_var * np.sqrt(2.0 / np.maximum(dof, 1))
    return np.where(np.isfinite(resid), np.where(misfit, noise_var + CREASE_RATIO * excess, -np.inf), np.inf)


class _Ambiguity:
    """Which crease pixels of a noisy scan the range does not give a face.

    A pixel whose centred window misfits beyond the noise lies at a crease.  On a noisy scan the
    pixels on the crease line lie on both faces within the noise: windows on either side contain
    them and fit, and the least residual picks a face by the noise's draw (or, where no window fits
    within the noise, a blend of both).  Such a pixel's diffuse prediction can be any face's, so a
    lobe fitted there (to the prediction's error) is not taken as measured.  Exact range (noise 0):
    none is ambiguous.  Kept per crease pixel (``rows``, ``cols``), a small share of the image.
    """

    def __init__(self, crease: np.ndarray, resid: np.ndarray, dof: np.ndarray, noise_var: float):
        self.shape, self.noise_var = crease.shape, noise_var
        where = np.nonzero(crease) if noise_var > 0.0 else (np.zeros(0, np.intp), np.zeros(0, np.intp))
        self.rows: np.ndarray = where[0]
        self.cols: np.ndarray = where[1]
        n = self.rows.size
        self.first = np.full((n, 3), np.nan)                   # the first fitting window's normal
        self.spread = np.zeros(n, bool)
        self.chosen = self.fits(resid[self.rows, self.cols], dof[self.rows, self.cols])   # the centred fits

    def fits(self, resid: np.ndarray, dof: np.ndarray) -> np.ndarray:
        """Windows whose mean squared residual stays within the noise's (``MISFIT_SIGMAS`` stds)."""
        with np.errstate(invalid="ignore"):
            return resid <= self.noise_var * (1.0 + MISFIT_SIGMAS * np.sqrt(2.0 / np.maximum(dof, 1)))

    def window(self, c: np.ndarray, r: np.ndarray, near: np.ndarray | None, count: np.ndarray, du: int, dv: int,
               wrap: bool) -> np.ndarray:
        """(n,) bool: the crease pixels the window at offset (du, dv) fits within the noise (recorded).

        ``c`` (H, W, 6, 3) and ``r`` (H, W): that window's coefficients and residual at every pixel
        (shifted); ``near``: its centre is not across a range jump (None: all); ``count`` (H, W) the
        windows' sizes (unshifted).
        """
        h, wd = self.shape
        i, j = self.rows + dv, self.cols + du
        j = j % wd if wrap else j
        inside = (i >= 0) & (i < h) & (j >= 0) & (j < wd)
        dof = np.full(i.size, -1.0)
        dof[inside] = count[i[inside], j[inside]] - 6
        ok = inside & self.fits(r[self.rows, self.cols], dof)
        if near is not None:
            ok &= near[self.rows, self.cols]
        if ok.any():
            cf = c[self.rows[ok], self.cols[ok]]               # (m, 6, 3); the pixel is at offset (-du, -dv)
            n = np.cross(cf[:, 1] - 2.0 * du * cf[:, 3] - dv * cf[:, 4], cf[:, 2] - du * cf[:, 4] - 2.0 * dv * cf[:, 5])
            with np.errstate(invalid="ignore", divide="ignore"):
                n /= np.linalg.norm(n, axis=-1, keepdims=True)
            first = self.first[ok]
            new = np.isnan(first[:, 0])
            first[new] = n[new]
            self.first[ok] = first
            self.spread[ok] |= np.abs(np.einsum("ij,ij->i", first, n)) < np.cos(np.radians(AMBIGUOUS_DEG))
        return ok

    def took(self, better: np.ndarray, ok: np.ndarray) -> None:
        """The pixels ``better`` (H, W) took the window whose fit :meth:`window` gave as ``ok``."""
        if self.rows.size:
            b = better[self.rows, self.cols]
            self.chosen[b] = ok[b]

    def result(self) -> np.ndarray:
        """(H, W) bool: the fitting windows disagree, or the window taken does not fit within the noise."""
        out = np.zeros(self.shape, bool)
        out[self.rows, self.cols] = self.spread | ~self.chosen
        return out


def _least_residual_window(coefs: np.ndarray, rel: np.ndarray, ok: np.ndarray, count: np.ndarray,
                           mono: np.ndarray, pts: np.ndarray, u: np.ndarray, v: np.ndarray, wrap: bool,
                           jump_mm: float | None, noise_mm: float
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Derivatives and fitted point at each pixel from the best-fitting window containing it.

    Parameters
    ----------
    coefs : (H, W, 6, 3) quadratic coefficients of every pixel's centred window (NaN: none).
    rel, ok, count : the windows' relative coordinates (H, W, m, 3), members (H, W, m), sizes (H, W).
    mono : (m, 6) monomials of the window offsets ``u``, ``v`` (m,).
    jump_mm : a window centred farther than this per pixel of offset is across a discontinuity.
    noise_mm : std of the range noise, mm.

    Returns
    -------
    dX/du, dX/dv : (H, W, 3) each; the fitted point minus the measured one (H, W, 3) mm; the
    pixels whose face is ambiguous (H, W) bool (:class:`_Ambiguity`).
    """
    fitted = np.matmul(mono, np.nan_to_num(coefs))            # (H, W, m, 3)
    sq = np.where(ok, np.square(rel - fitted).sum(-1), 0.0).sum(-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        resid = np.where(np.isfinite(coefs[..., 0, 0]) & (count > 6), sq / np.maximum(count - 6, 1), np.nan)
    # an off-centre window must fit clearly better than the centred one: with range noise
    # the least of 25 residuals is always a little smaller, and the derivative of a
    # quadratic at its window's edge is noisier than at its centre
    noise_var = float(noise_mm) ** 2
    best = _switch_threshold(resid, count - 6, noise_var)
    amb = _Ambiguity(np.isfinite(best) & (best > -np.inf), resid, count - 6, noise_var)
    xu, xv, off = coefs[..., 1, :].copy(), coefs[..., 2, :].copy(), coefs[..., 0, :].copy()
    sec = coefs[..., 3:, :].copy()                             # the taken quadratic's second-order terms
    for k, (du, dv) in enumerate(zip(u.astype(int), v.astype(int), strict=True)):
        if du == 0 and dv == 0:
            continue
        c = shifted(coefs, du, dv, wrap=wrap)                  # window centred at (h + dv, k + du)
        r = shifted(resid, du, dv, wrap=wrap)
        near = None
        if jump_mm is not None:
            with np.errstate(invalid="ignore"):
                near = (np.linalg.norm(shifted(pts, du, dv, wrap=wrap) - pts, axis=-1)
                        <= jump_mm * max(abs(du), abs(dv)))
        fitting = amb.window(c, r, near, count, du, dv, wrap) if amb.rows.size else None
        better = r < best if near is None else (r < best) & near
        if not np.any(better):
            continue
        if fitting is not None:
            amb.took(better, fitting)
        cb = c[better]                                         # (n, 6, 3); the pixel is at offset (-du, -dv)
        xu[better] = cb[:, 1] - 2.0 * du * cb[:, 3] - dv * cb[:, 4]
        xv[better] = cb[:, 2] - du * cb[:, 4] - 2.0 * dv * cb[:, 5]
        sec[better] = cb[:, 3:]
        # the window's centre point lies at rel[k] from the pixel; the fit there is relative to it
        off[better] = (rel[better, k] + cb[:, 0] - du * cb[:, 1] - dv * cb[:, 2]
                       + du * du * cb[:, 3] + du * dv * cb[:, 4] + dv * dv * cb[:, 5])
        best[better] = r[better]
    ambiguous = amb.result()
    if noise_var > 0.0:
        ambiguous |= turn_deg(xu, xv, sec) > AMBIGUOUS_DEG
    return xu, xv, off, ambiguous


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
