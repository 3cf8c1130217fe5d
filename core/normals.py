"""Surface normals of a cylindrical range image.

The Yokoya-Levine operator (METHOD.md, "Normals"): in a ``w x w`` window
around each pixel, each of X, Y, Z is fitted as a quadratic in the pixel
offsets ``(u, v)`` (u along columns, v along rows) by least squares; the
normal is ``normalize(dX/du x dX/dv)`` at the window centre, oriented towards
the camera of the pixel's column.  NaN neighbours are skipped.  Columns wrap
around 360 degrees, rows do not.

Everything is vectorized over the image: pixels whose window is complete
share one normal-equation matrix, so their derivatives are two fixed linear
filters; the few pixels with missing neighbours get their own small 6x6
systems, solved in one batched call (a plane fit where the quadratic is not
determined).
"""

from __future__ import annotations

import numpy as np

#: systems with a larger condition number fall back to a plane fit, then to invalid
_MAX_COND = 1e8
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
    src_rows = slice(max(dv, 0), h + min(dv, 0))
    dst_rows = slice(max(-dv, 0), h + min(-dv, 0))
    if wrap:
        out[dst_rows] = np.roll(a[src_rows], -du, axis=1)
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


def pixel_pitch(points: np.ndarray, *, wrap: bool = True) -> float:
    """Median distance (mm) between valid row and column neighbours; 0 if there are none."""
    pts = np.asarray(points, dtype=np.float64)
    d = [np.linalg.norm(_shifted(pts, du, dv, wrap=wrap) - pts, axis=-1) for du, dv in ((1, 0), (0, 1))]
    d = np.concatenate([x[~np.isnan(x)] for x in d])
    return float(np.median(d)) if len(d) else 0.0


def quadratic_normals(points: np.ndarray, camera_world: np.ndarray, w: int = 5,
                      min_valid: int | None = None, *, wrap: bool = True,
                      max_jump: float | None = MAX_JUMP) -> np.ndarray:
    """Yokoya-Levine normals of a range image.

    Parameters
    ----------
    points : (H, W, 3) float, mm, world frame; NaN where invalid.
    camera_world : (W, 3) float, mm, camera position of every column.
    w : odd window size, >= 3.
    min_valid : fewest valid pixels in the window (centre included) for a
        normal; default 6, the number of quadratic coefficients.
    wrap : columns are periodic (the image spans 360 degrees).
    max_jump : a neighbour ``r`` pixels away (Chebyshev distance) farther
        than ``max_jump * r`` median pixel pitches from the centre point lies
        across a range discontinuity (another surface) and is skipped; None
        keeps every valid neighbour.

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
    min_valid = 6 if min_valid is None else int(min_valid)
    h, wd = pts.shape[:2]
    centre_ok = ~np.isnan(pts[..., 0])
    u, v = _offsets(w)
    mono = _monomials(u, v)                                   # (m, 6)
    # neighbour coordinates relative to the centre point (better conditioned), NaN if missing
    rel = np.stack([_shifted(pts, int(du), int(dv), wrap=wrap) - pts for du, dv in zip(u, v)], axis=2)
    ok = ~np.isnan(rel[..., 0])                               # (H, W, m)
    if max_jump is not None:
        ring = np.maximum(np.abs(u), np.abs(v))
        limit = max_jump * pixel_pitch(pts, wrap=wrap) * ring
        with np.errstate(invalid="ignore"):
            ok &= ~(np.linalg.norm(rel, axis=-1) > limit)
    count = ok.sum(axis=2)
    rel = np.where(ok[..., None], rel, 0.0)

    xu = np.full((h, wd, 3), np.nan)
    xv = np.full((h, wd, 3), np.nan)
    full = centre_ok & (count == len(u))
    # complete windows: derivative filters from the shared normal equations
    coef = np.linalg.solve(mono.T @ mono, mono.T)             # (6, m): least-squares coefficients
    r_full = rel[full]                                        # (n, m, 3)
    xu[full] = np.einsum("m,nmc->nc", coef[1], r_full)
    xv[full] = np.einsum("m,nmc->nc", coef[2], r_full)

    part = centre_ok & ~full & (count >= min_valid)
    if np.any(part):
        okp = ok[part].astype(np.float64)                      # (n, m)
        rp = rel[part]                                         # (n, m, 3)
        a_u, a_v, solved = _fit_partial(okp, rp, mono, 6)
        lin = ~solved
        if np.any(lin):
            b_u, b_v, solved_lin = _fit_partial(okp[lin], rp[lin], mono[:, :3], 3)
            a_u[lin], a_v[lin] = b_u, b_v
            solved[lin] = solved_lin
        a_u[~solved] = np.nan
        a_v[~solved] = np.nan
        xu[part], xv[part] = a_u, a_v
    return _orient(xu, xv, pts, cam)


def _fit_partial(ok: np.ndarray, rel: np.ndarray, mono: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched least squares on windows with missing neighbours.

    Parameters
    ----------
    ok : (n, m) 0/1 weights of the neighbours.
    rel : (n, m, 3) neighbour coordinates (0 where missing).
    mono : (m, k) monomials; columns 1 and 2 are u and v.

    Returns
    -------
    d/du, d/dv : (n, 3) each; solved : (n,) bool, False where ill-conditioned.
    """
    outer = (mono[:, :, None] * mono[:, None, :]).reshape(len(mono), k * k)
    mat = (ok @ outer).reshape(-1, k, k)                      # (n, k, k)
    rhs = np.einsum("nm,mk,nmc->nkc", ok, mono, rel)          # (n, k, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        solved = np.linalg.cond(mat) < _MAX_COND
    a_u = np.full((len(ok), 3), np.nan)
    a_v = np.full((len(ok), 3), np.nan)
    if np.any(solved):
        sol = np.linalg.solve(mat[solved], rhs[solved])       # (s, k, 3)
        a_u[solved], a_v[solved] = sol[:, 1], sol[:, 2]
    return a_u, a_v, solved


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
