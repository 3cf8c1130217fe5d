"""Surface normals of a cylindrical range image (docs/method.md, "Normals").

:func:`quadratic_normals`: the Yokoya-Levine operator.  In a ``w x w`` window around each pixel,
X, Y and Z are each fitted as a quadratic in the pixel offsets ``(u, v)`` (u along columns, v
along rows); the normal is ``normalize(dX/du x dX/dv)`` at the centre, turned towards the
camera of the pixel's column.  Points are (H, W, 3) mm, NaN where invalid (skipped); columns
wrap around 360 degrees, rows do not.  Complete windows share two fixed linear filters; pixels
with missing neighbours get batched 6 x 6 systems (a plane where the quadratic is undetermined).
``crease_aware=True`` takes, near a fold, the best-fitting window on one side.
docs/estimation.md, "Normals at creases".
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from core.parallel import thread_count

#: systems with a larger condition number fall back to a plane fit, then to invalid
_MAX_COND = 1e8
#: crease-aware normals use an off-centre window only where its residual is below this share of the centred one's
CREASE_RATIO = 0.3
#: neighbours farther than this many pixel pitches per pixel of offset are another surface
MAX_JUMP = 4.0


def _offsets(w: int) -> tuple[np.ndarray, np.ndarray]:
    """(w*w,) column offsets u and row offsets v of a window, row-major."""
    r = w // 2
    v, u = np.mgrid[-r:r + 1, -r:r + 1]
    return u.ravel().astype(np.float64), v.ravel().astype(np.float64)


def _monomials(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(n, 6) monomials 1, u, v, u^2, uv, v^2."""
    return np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=-1)


def _shifted(a: np.ndarray, du: int, dv: int, *, wrap: bool) -> np.ndarray:
    """``a[h + dv, k + du]`` for every pixel; NaN outside the image (rows always, columns unless wrap)."""
    h, w = a.shape[:2]
    out = np.full_like(a, np.nan)
    if abs(dv) >= h or (not wrap and abs(du) >= w):
        return out      # the shift leaves the image (windows taller than a tiny scan)
    src_rows = slice(max(dv, 0), h + min(dv, 0))
    dst_rows = slice(max(-dv, 0), h + min(-dv, 0))
    if wrap:                # out[:, k] = a[:, (k + du) % w], by two slice copies (np.roll's values, no temporary)
        s = du % w
        out[dst_rows, :w - s] = a[src_rows, s:]
        out[dst_rows, w - s:] = a[src_rows, :s]
    else:
        src_cols = slice(max(du, 0), w + min(du, 0))
        dst_cols = slice(max(-du, 0), w + min(-du, 0))
        out[dst_rows, dst_cols] = a[src_rows, src_cols]
    return out


def _orient(xu: np.ndarray, xv: np.ndarray, points: np.ndarray, camera_world: np.ndarray) -> np.ndarray:
    """Unit ``xu x xv`` flipped towards the camera; NaN where degenerate."""
    n = np.cross(xu, xv)
    norm = np.linalg.norm(n, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = n / norm[..., None]
    n[~(norm > 0)] = np.nan
    view = camera_world[None, :, :] - points
    flip = np.einsum("...i,...i->...", n, view) < 0
    n[flip] = -n[flip]
    return n


def _neighbour_distances(points: np.ndarray, *, wrap: bool) -> tuple[np.ndarray, np.ndarray]:
    """Distances (mm) to the next column and to the next row, where both pixels are valid (1-D each)."""
    pts = np.asarray(points, dtype=np.float64)
    d = [np.linalg.norm(_shifted(pts, du, dv, wrap=wrap) - pts, axis=-1) for du, dv in ((1, 0), (0, 1))]
    return d[0][~np.isnan(d[0])], d[1][~np.isnan(d[1])]


def pixel_pitch(points: np.ndarray, *, wrap: bool = True) -> float:
    """Median distance (mm) between valid row and column neighbours; 0 if there are none."""
    d = np.concatenate(_neighbour_distances(points, wrap=wrap))
    return float(np.median(d)) if len(d) else 0.0


def pitches(points: np.ndarray, *, wrap: bool = True) -> tuple[float, float]:
    """Median distances (mm) to the next column and to the next row; 0 where there are none."""
    du, dv = _neighbour_distances(points, wrap=wrap)
    return (float(np.median(du)) if len(du) else 0.0, float(np.median(dv)) if len(dv) else 0.0)


def quadratic_normals(points: np.ndarray, camera_world: np.ndarray, w: int = 5,
                      min_valid: int | None = None, *, wrap: bool = True,
                      max_jump: float | None = MAX_JUMP, crease_aware: bool = False) -> np.ndarray:
    """Yokoya-Levine normals of a range image.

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
        across a range discontinuity (another surface) and is skipped; None
        keeps every valid neighbour.
    crease_aware : among the ``w x w`` windows that contain the pixel (its
        own and those of its neighbours), use the quadratic of the one with
        the smallest mean squared fit residual, differentiated at the pixel.
        Near a crease (a discontinuity of the first derivative) the centred
        window straddles it and no quadratic fits; a window on one side
        does, so the pixel gets its own face's normal instead of a blend.
        An off-centre window wins only where its mean squared residual is
        below ``CREASE_RATIO`` (0.3) times the centred one's, so on smooth
        noisy surfaces the centred fit (the least noisy) is kept.

    Returns
    -------
    (H, W, 3) float64 unit normals with ``N . V >= 0``; NaN where the centre
    is invalid, the window holds fewer than ``min_valid`` valid pixels, or
    not even a plane is determined.
    """
    if w < 3 or w % 2 == 0:
        raise ValueError(f"window size must be odd and >= 3, got {w}")
    pts = np.asarray(points, dtype=np.float64)
    cam = np.asarray(camera_world, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[2] != 3 or cam.shape != (pts.shape[1], 3):
        raise ValueError(f"points must be (H, W, 3) and camera_world (W, 3); got {pts.shape} and {cam.shape}")
    min_valid = 4 if min_valid is None else int(min_valid)
    jump_mm = None if max_jump is None else max_jump * pixel_pitch(pts, wrap=wrap)
    if crease_aware:
        return _crease_aware_normals(pts, cam, w, min_valid, wrap, jump_mm)
    return _in_threads(lambda band: _filter_normals(band, cam, w, min_valid, wrap, jump_mm), pts, w // 2)


#: rows per thread below which the filter fit runs in one thread
_MIN_ROWS_PER_THREAD = 64


def _in_threads(fit: Callable[[np.ndarray], np.ndarray], pts: np.ndarray, halo: int,
                min_bands: int = 1) -> np.ndarray:
    """``fit`` of equal row bands with ``halo`` rows of context each side, in threads.

    At least one band per core (bands of at least ``_MIN_ROWS_PER_THREAD`` rows) and at
    least ``min_bands``; one band per core runs at a time.  numpy releases the GIL in its
    array loops, so the bands run in parallel; rows do not wrap and a pixel's fit reaches
    ``halo`` rows, so the bands give the whole image's result.
    """
    h = pts.shape[0]
    cores = thread_count()
    n = max(1, min_bands, min(cores, h // _MIN_ROWS_PER_THREAD))
    if n == 1:
        return fit(pts)
    edges = np.linspace(0, h, n + 1).astype(int)

    def one(i: int) -> np.ndarray:
        r0, r1 = edges[i], edges[i + 1]
        a, b = max(0, r0 - halo), min(h, r1 + halo)
        return fit(pts[a:b])[r0 - a:r1 - a]

    with ThreadPoolExecutor(min(cores, n)) as pool:
        return np.concatenate(list(pool.map(one, range(n))), axis=0)


def _filter_normals(pts: np.ndarray, cam: np.ndarray, w: int, min_valid: int, wrap: bool,
                    jump_mm: float | None) -> np.ndarray:
    """Normals of complete windows by two derivative filters, of the others by small systems."""
    h, wd = pts.shape[:2]
    centre_ok = ~np.isnan(pts[..., 0])
    u, v = _offsets(w)
    mono = _monomials(u, v)                                   # (m, 6)
    lsq = np.linalg.solve(mono.T @ mono, mono.T)              # (6, m): least-squares coefficients
    # complete windows share one normal-equation matrix: the derivatives are two fixed filters,
    # applied one offset at a time (no (H, W, m, 3) stack, so large windows stay cheap)
    ok = np.zeros((len(u), h, wd), bool)                      # window members, offset first
    xu = np.zeros((h, wd, 3))
    xv = np.zeros((h, wd, 3))
    term = np.empty((h, wd, 3))
    for k, (du, dv) in enumerate(zip(u, v, strict=True)):
        rel = _shifted(pts, int(du), int(dv), wrap=wrap)
        rel -= pts                                            # relative to the centre: well conditioned
        member = _members(rel, jump_mm, du, dv)
        ok[k] = member
        np.copyto(rel, 0.0, where=~member[..., None])
        xu += np.multiply(rel, lsq[1, k], out=term)
        xv += np.multiply(rel, lsq[2, k], out=term)
    count = ok.sum(axis=0)
    full = centre_ok & (count == len(u))
    xu[~full] = np.nan
    xv[~full] = np.nan

    part = centre_ok & ~full & (count >= min_valid)
    if np.any(part):
        okp = ok[:, part].T                                    # (n, m)
        rp = np.stack([(_shifted(pts, int(du), int(dv), wrap=wrap) - pts)[part]
                       for du, dv in zip(u, v, strict=True)], axis=1)
        rp[~okp] = 0.0                                         # (n, m, 3)
        sol = _fit_window(okp.astype(np.float64), rp, mono)
        xu[part], xv[part] = sol[:, 1], sol[:, 2]
    return _orient(xu, xv, pts, cam)


def _members(rel: np.ndarray, jump_mm: float | None, du: float, dv: float) -> np.ndarray:
    """(H, W) bool: the neighbour at offset (du, dv) is valid and not across a range jump."""
    member = ~np.isnan(rel[..., 0])
    if jump_mm is not None:
        limit = (jump_mm * max(abs(du), abs(dv))) ** 2
        with np.errstate(invalid="ignore"):
            member &= ~(np.einsum("...i,...i->...", rel, rel) > limit)
    return member


def _fit_window(okp: np.ndarray, rp: np.ndarray, mono: np.ndarray) -> np.ndarray:
    """Quadratic fits of incomplete windows, a plane where the quadratic is not determined.

    Parameters
    ----------
    okp : (n, m) float 0/1 window members; rp : (n, m, 3) their relative coordinates (0 elsewhere).

    Returns
    -------
    (n, 6, 3) coefficients (the plane's three, then zeros), NaN where not even a plane is determined.
    """
    sol, solved = _fit_partial(okp, rp, mono, 6)
    lin = ~solved
    if np.any(lin):
        sol_lin, solved_lin = _fit_partial(okp[lin], rp[lin], mono[:, :3], 3)
        sol[lin] = 0.0
        sol[lin, :3] = sol_lin
        solved[lin] = solved_lin
    sol[~solved] = np.nan
    return sol


#: window members (pixels x offsets) the crease-aware fit holds at once; larger images go in row bands
_CREASE_BUDGET = 3_000_000


def _crease_aware_normals(pts: np.ndarray, cam: np.ndarray, w: int, min_valid: int, wrap: bool,
                          jump_mm: float | None) -> np.ndarray:
    """:func:`quadratic_normals` with ``crease_aware``, in bands of rows when the image is large.

    A pixel's result depends on the windows centred within ``w // 2`` of it, which reach
    ``w // 2`` further: each band is computed with that many rows of context either side
    (rows do not wrap), so the bands give exactly the whole image's result.
    """
    h, wd = pts.shape[:2]
    return _in_threads(lambda band: _crease_aware_band(band, cam, w, min_valid, wrap, jump_mm), pts,
                       2 * (w // 2), min_bands=-(-h * wd * w * w // _CREASE_BUDGET))


def _crease_aware_band(pts: np.ndarray, cam: np.ndarray, w: int, min_valid: int, wrap: bool,
                       jump_mm: float | None) -> np.ndarray:
    """Every pixel's own quadratic, then the best-fitting window containing each pixel."""
    h, wd = pts.shape[:2]
    centre_ok = ~np.isnan(pts[..., 0])
    u, v = _offsets(w)
    mono = _monomials(u, v)                                   # (m, 6)
    rel = np.stack([_shifted(pts, int(du), int(dv), wrap=wrap) - pts for du, dv in zip(u, v, strict=True)], axis=2)
    ok = np.stack([_members(rel[:, :, k], jump_mm, du, dv)
                   for k, (du, dv) in enumerate(zip(u, v, strict=True))], axis=2)
    count = ok.sum(axis=2)
    rel = np.where(ok[..., None], rel, 0.0)
    coefs = np.full((h, wd, 6, 3), np.nan)                   # quadratic of each pixel's own window
    full = centre_ok & (count == len(u))
    lsq = np.linalg.solve(mono.T @ mono, mono.T)
    coefs[full] = np.matmul(lsq, rel[full])                   # (n, 6, 3)
    part = centre_ok & ~full & (count >= min_valid)
    if np.any(part):
        coefs[part] = _fit_window(ok[part].astype(np.float64), rel[part], mono)
    xu, xv = _least_residual_window(coefs, rel, ok, count, mono, pts, u, v, wrap, jump_mm)
    return _orient(xu, xv, pts, cam)


def _least_residual_window(coefs: np.ndarray, rel: np.ndarray, ok: np.ndarray, count: np.ndarray,
                           mono: np.ndarray, pts: np.ndarray, u: np.ndarray, v: np.ndarray, wrap: bool,
                           jump_mm: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Derivatives at each pixel from the best-fitting window containing it.

    Parameters
    ----------
    coefs : (H, W, 6, 3) quadratic coefficients of every pixel's centred window (NaN: none).
    rel, ok, count : the windows' relative coordinates (H, W, m, 3), members (H, W, m), sizes (H, W).
    mono : (m, 6) monomials of the window offsets ``u``, ``v`` (m,).
    jump_mm : a window centred farther than this per pixel of offset is across a discontinuity.

    Returns
    -------
    dX/du, dX/dv : (H, W, 3) each.
    """
    fitted = np.matmul(mono, np.nan_to_num(coefs))            # (H, W, m, 3)
    sq = np.where(ok, np.square(rel - fitted).sum(-1), 0.0).sum(-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        resid = np.where(np.isfinite(coefs[..., 0, 0]) & (count > 6), sq / np.maximum(count - 6, 1), np.nan)
    best = np.where(np.isfinite(resid), resid, np.inf)
    # an off-centre window must fit clearly better than the centred one: with range noise
    # the least of 25 residuals is always a little smaller, and the derivative of a
    # quadratic at its window's edge is noisier than at its centre
    best = best * CREASE_RATIO
    xu, xv = coefs[..., 1, :].copy(), coefs[..., 2, :].copy()
    for du, dv in zip(u.astype(int), v.astype(int), strict=True):
        if du == 0 and dv == 0:
            continue
        c = _shifted(coefs, du, dv, wrap=wrap)                 # window centred at (h + dv, k + du)
        r = _shifted(resid, du, dv, wrap=wrap)
        better = r < best
        if jump_mm is not None:
            with np.errstate(invalid="ignore"):
                near = (np.linalg.norm(_shifted(pts, du, dv, wrap=wrap) - pts, axis=-1)
                        <= jump_mm * max(abs(du), abs(dv)))
            better &= near
        if not np.any(better):
            continue
        cb = c[better]                                         # (n, 6, 3); the pixel is at offset (-du, -dv)
        xu[better] = cb[:, 1] - 2.0 * du * cb[:, 3] - dv * cb[:, 4]
        xv[better] = cb[:, 2] - du * cb[:, 4] - 2.0 * dv * cb[:, 5]
        best[better] = r[better]
    return xu, xv


def _fit_partial(ok: np.ndarray, rel: np.ndarray, mono: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Batched least squares on windows with missing neighbours.

    Parameters
    ----------
    ok : (n, m) 0/1 weights of the neighbours.
    rel : (n, m, 3) neighbour coordinates (0 where missing).
    mono : (m, k) monomials; columns 1 and 2 are u and v.

    Returns
    -------
    coefficients : (n, k, 3), NaN where not solved; solved : (n,) bool, False where ill-conditioned.
    """
    outer = (mono[:, :, None] * mono[:, None, :]).reshape(len(mono), k * k)
    mat = (ok @ outer).reshape(-1, k, k)                      # (n, k, k)
    rhs = np.matmul(mono.T, ok[..., None] * rel)              # (n, k, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        solved = np.linalg.cond(mat) < _MAX_COND
    out = np.full((len(ok), k, 3), np.nan)
    if np.any(solved):
        out[solved] = np.linalg.solve(mat[solved], rhs[solved])   # (s, k, 3)
    return out, solved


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
        fwd = _shifted(pts, du, dv, wrap=wrap) - pts
        bwd = pts - _shifted(pts, -du, -dv, wrap=wrap)
        return np.where(np.isnan(fwd[..., :1]), bwd, fwd)

    return _orient(diff(1, 0), diff(0, 1), pts, cam)


def angular_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in degrees between unit vectors ``a`` and ``b`` (..., 3); NaN where either is NaN."""
    c = np.clip(np.einsum("...i,...i->...", a, b), -1.0, 1.0)
    return np.degrees(np.arccos(c))
