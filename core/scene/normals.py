"""Surface normals of a cylindrical range image (docs/method.md, "Normals").

:func:`quadratic_normals`: the Yokoya-Levine operator.  In a ``w x w`` window around each pixel,
X, Y and Z are each fitted as a quadratic in the pixel offsets ``(u, v)`` (u along columns, v
along rows); the normal is ``normalize(dX/du x dX/dv)`` at the centre, turned towards the
camera of the pixel's column.  Points are (H, W, 3) mm, NaN where invalid (skipped); columns
wrap around 360 degrees, rows do not.  Complete windows share fixed linear filters; pixels
with missing neighbours get batched 6 x 6 systems (a plane where the quadratic is undetermined).
``crease_aware=True`` takes, near a fold, the best-fitting window on one side
(:mod:`core.scene.crease_fit`).  :func:`quadratic_fit` gives the fitted points too.
docs/estimation.md, "Normals at creases"; the machinery: :mod:`core.scene.window_fit`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from core.scene.crease_fit import crease_aware_fit
from core.scene.window_fit import column_offsets, fit_window, in_threads, members, monomials, offsets, orient, shifted

#: neighbours farther than this many pixel pitches per pixel of offset are another surface
MAX_JUMP = 4.0


def _neighbour_distances(points: np.ndarray, *, wrap: bool) -> tuple[np.ndarray, np.ndarray]:
    """Distances (mm) to the next column and to the next row, where both pixels are valid (1-D each)."""
    pts = np.asarray(points, dtype=np.float64)
    d = [np.linalg.norm(shifted(pts, du, dv, wrap=wrap) - pts, axis=-1) for du, dv in ((1, 0), (0, 1))]
    return d[0][~np.isnan(d[0])], d[1][~np.isnan(d[1])]


def pixel_pitch(points: np.ndarray, *, wrap: bool = True) -> float:
    """Median distance (mm) between valid row and column neighbours; 0 if there are none."""
    d = np.concatenate(_neighbour_distances(points, wrap=wrap))
    return float(np.median(d)) if len(d) else 0.0


def pitches(points: np.ndarray, *, wrap: bool = True) -> tuple[float, float]:
    """Median distances (mm) to the next column and to the next row; 0 where there are none."""
    du, dv = _neighbour_distances(points, wrap=wrap)
    return (float(np.median(du)) if len(du) else 0.0, float(np.median(dv)) if len(dv) else 0.0)


def jump_limits(points: np.ndarray, max_jump: float, *, wrap: bool = True) -> tuple[float, float]:
    """mm per column step and per row step beyond which a neighbour lies across a range jump: ``max_jump`` times
    the median pitch of both directions together, or half a direction's own median where that is larger (with
    one limit, rows over ``max_jump`` column pitches apart, a wide short image, were all jumps: no normal)."""
    du, dv = _neighbour_distances(points, wrap=wrap)
    both = np.concatenate((du, dv))
    p = float(np.median(both)) if len(both) else 0.0
    pu, pv = (float(np.median(d)) if len(d) else 0.0 for d in (du, dv))
    return max_jump * max(p, pu / 2.0), max_jump * max(p, pv / 2.0)


def quadratic_normals(points: np.ndarray, camera_world: np.ndarray, w: int = 5,
                      min_valid: int | None = None, *, wrap: bool = True,
                      max_jump: float | None = MAX_JUMP, crease_aware: bool = False,
                      noise_mm: float = 0.0) -> np.ndarray:
    """Yokoya-Levine normals of a range image: :func:`quadratic_fit`'s normals."""
    return quadratic_fit(points, camera_world, w, min_valid, wrap=wrap, max_jump=max_jump,
                         crease_aware=crease_aware, noise_mm=noise_mm)[0]


class QuadraticFit(NamedTuple):
    """:func:`quadratic_fit`'s result (fields below)."""

    normals: np.ndarray
    offsets: np.ndarray
    ambiguous: np.ndarray


def quadratic_fit(points: np.ndarray, camera_world: np.ndarray, w: int = 5,
                  min_valid: int | None = None, *, wrap: bool = True,
                  max_jump: float | None = MAX_JUMP, crease_aware: bool = False,
                  noise_mm: float = 0.0) -> QuadraticFit:
    """Yokoya-Levine normals of a range image, and the fitted surface's points.

    Parameters
    ----------
    points : (H, W, 3) float, mm, world frame; NaN where invalid.
    camera_world : (W, 3) float, mm, camera position of every column.
    w : odd window size, >= 3.
    min_valid : fewest valid pixels in the window (centre included) for a
        normal; default 4.  The quadratic (6 coefficients) is fitted where
        it is determined; with fewer valid neighbours, or where they lie too
        unevenly for it (a surface seen edge-on at a silhouette), a plane
        (3 coefficients, least squares over at least 4 points) is fitted
        instead.
    wrap : columns are periodic (the image spans 360 degrees).
    max_jump : a neighbour ``r`` pixels away (Chebyshev distance) farther
        than ``max_jump * r`` median pixel pitches from the centre point lies
        across a range discontinuity (another surface) and is skipped, the
        pitch a direction's own where larger (:func:`jump_limits`); None
        keeps every valid neighbour.
    crease_aware : among the ``w x w`` windows that contain the pixel (its
        own and those of its neighbours), use the quadratic of the one with
        the smallest mean squared fit residual, differentiated at the pixel.
        Near a crease (a discontinuity of the first derivative) the centred
        window straddles it and no quadratic fits; a window on one side
        does, so the pixel gets its own face's normal instead of a blend.
        An off-centre window wins only where the centred one misfits beyond
        the range noise and it leaves less than ``CREASE_RATIO`` (0.3) of that
        misfit, so on smooth noisy surfaces the centred fit (the least noisy)
        is kept (:mod:`core.scene.crease_fit`).
    noise_mm : std of the range noise along the rays, mm (0: exact range).

    Returns
    -------
    normals : (H, W, 3) float64 unit normals with ``N . V >= 0``; NaN where
        the centre is invalid, the window holds fewer than ``min_valid`` valid
        pixels, or not even a plane is determined.
    offsets : (H, W, 3) float64 mm, the fitted quadratic at the pixel minus the
        measured point (the window's smoothing of the range noise); NaN likewise.
    ambiguous : (H, W) bool, crease-aware on a noisy scan only: pixels whose normal the
        noisy range does not give (a crease the noise hides,
        :func:`core.scene.crease_fit.hidden_crease`); all False otherwise.
    """
    if w < 3 or w % 2 == 0:
        raise ValueError(f"window size must be odd and >= 3, got {w}")
    pts = np.asarray(points, dtype=np.float64)
    cam = np.asarray(camera_world, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[2] != 3 or cam.shape != (pts.shape[1], 3):
        raise ValueError(f"points must be (H, W, 3) and camera_world (W, 3); got {pts.shape} and {cam.shape}")
    min_valid = 4 if min_valid is None else int(min_valid)
    jump_mm = None if max_jump is None else jump_limits(pts, max_jump, wrap=wrap)
    if crease_aware:
        fit = crease_aware_fit(pts, cam, w, min_valid, wrap, jump_mm, noise_mm)
    else:
        fit = in_threads(lambda band: _filter_fit(band, cam, w, min_valid, wrap, jump_mm), pts, w // 2)
    ambiguous = fit[..., 6] > 0.5 if fit.shape[-1] > 6 else np.zeros(fit.shape[:2], bool)
    return QuadraticFit(fit[..., :3], fit[..., 3:6], ambiguous)



def _filter_fit(pts: np.ndarray, cam: np.ndarray, w: int, min_valid: int, wrap: bool,
                jump_mm: tuple[float, float] | None) -> np.ndarray:
    """(H, W, 6) normals and fitted offsets: complete windows by fixed filters, the others by small systems."""
    h, wd = pts.shape[:2]
    centre_ok = ~np.isnan(pts[..., 0])
    u, v = offsets(w)
    cols = column_offsets(cam, u, wrap)                       # (m, W) where the columns are uneven
    mono = monomials(u, v) if cols is None else monomials(cols.T, v)      # (m, 6) or (W, m, 6)
    lsq = np.linalg.solve(np.swapaxes(mono, -1, -2) @ mono, np.swapaxes(mono, -1, -2))   # (6, m) or (W, 6, m)
    lsq = lsq if cols is None else lsq.transpose(1, 2, 0)[..., None, :, None]  # (6, m, 1, W, 1) per column
    # complete windows share one normal-equation matrix: the derivatives are fixed filters,
    # applied one offset at a time (no (H, W, m, 3) stack, so large windows stay cheap)
    ok = np.zeros((len(u), h, wd), bool)                      # window members, offset first
    xu = np.zeros((h, wd, 3))
    xv = np.zeros((h, wd, 3))
    off = np.zeros((h, wd, 3))
    term = np.empty((h, wd, 3))
    for k, (du, dv) in enumerate(zip(u, v, strict=True)):
        rel = shifted(pts, int(du), int(dv), wrap=wrap)
        rel -= pts                                            # relative to the centre: well conditioned
        member = members(rel, jump_mm, du, dv)
        ok[k] = member
        np.copyto(rel, 0.0, where=~member[..., None])
        xu += np.multiply(rel, lsq[1, k], out=term)
        xv += np.multiply(rel, lsq[2, k], out=term)
        off += np.multiply(rel, lsq[0, k], out=term)
    count = ok.sum(axis=0)
    full = centre_ok & (count == len(u))
    xu[~full] = np.nan
    xv[~full] = np.nan
    off[~full] = np.nan

    part = centre_ok & ~full & (count >= min_valid)
    if np.any(part):
        okp = ok[:, part].T                                    # (n, m)
        rp = np.stack([(shifted(pts, int(du), int(dv), wrap=wrap) - pts)[part]
                       for du, dv in zip(u, v, strict=True)], axis=1)
        rp[~okp] = 0.0                                         # (n, m, 3)
        sol = fit_window(okp.astype(np.float64), rp, mono if cols is None else mono[np.nonzero(part)[1]])
        xu[part], xv[part], off[part] = sol[:, 1], sol[:, 2], sol[:, 0]
    return np.concatenate([orient(xu, xv, pts, cam), off], axis=-1)



def cross_normals(points: np.ndarray, camera_world: np.ndarray, *, wrap: bool = True) -> np.ndarray:
    """Raw normals from the cross product of differences to neighbouring pixels.

    ``dX/du`` is the difference to the next column (the previous one where
    that is missing), ``dX/dv`` likewise along rows; no smoothing.  The
    baseline the quadratic fit is compared against.

    Parameters
    ----------
    points : (H, W, 3) float, mm; NaN where invalid.
    camera_world : (W, 3) float, mm.

    Returns
    -------
    (H, W, 3) float64 unit normals towards the camera; NaN where undefined.
    """
    pts = np.asarray(points, dtype=np.float64)
    cam = np.asarray(camera_world, dtype=np.float64)

    def diff(du: int, dv: int) -> np.ndarray:
        fwd = shifted(pts, du, dv, wrap=wrap) - pts
        bwd = pts - shifted(pts, -du, -dv, wrap=wrap)
        return np.where(np.isnan(fwd[..., :1]), bwd, fwd)

    return orient(diff(1, 0), diff(0, 1), pts, cam)


def angular_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in degrees between unit vectors ``a`` and ``b`` (..., 3); NaN where either is NaN."""
    c = np.clip(np.einsum("...i,...i->...", a, b), -1.0, 1.0)
    return np.degrees(np.arccos(c))
