"""Least-squares fits of quadratics over ``w x w`` windows of a range image: the shared machinery.

A window's offsets ``(u, v)`` (u along columns, v along rows), its monomials, images shifted by an
offset (columns wrap around 360 degrees, rows do not), the members of a window (valid, not across
a range jump), batched fits of incomplete windows, the ``xu x xv`` normal turned towards the camera,
and row bands in threads.  Used by :mod:`core.scene.normals`, :mod:`core.scene.crease_fit` and
:mod:`core.scene.normal_window`.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from core.parallel import thread_count

#: systems with a larger condition number fall back to a plane fit, then to invalid
MAX_COND = 1e8

def offsets(w: int) -> tuple[np.ndarray, np.ndarray]:
    """(w*w,) column offsets u and row offsets v of a window, row-major."""
    r = w // 2
    v, u = np.mgrid[-r:r + 1, -r:r + 1]
    return u.ravel().astype(np.float64), v.ravel().astype(np.float64)


def monomials(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(..., 6) monomials 1, u, v, u^2, uv, v^2 of offsets ``u``, ``v`` (...)."""
    u, v = np.broadcast_arrays(u, v)
    return np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=-1)


#: columns whose steps differ from their mean by less than this share are evenly spaced
EVEN_STEPS = 1e-6


def column_offsets(camera_world: np.ndarray, u: np.ndarray, wrap: bool) -> np.ndarray | None:
    """(m, W) the window's column offsets ``u`` (m,) as head angle, in mean column steps, per column; None
    when the columns are evenly spaced (the integer offsets are then exact).

    A rig may list uneven column angles (docs/session_format.md): a quadratic in the column index then
    bends what is smooth in angle, and its derivative tilts the normal (docs/estimation.md, "Uneven
    columns").  The angles are the cameras' (``camera_world`` (W, 3) mm) about the axis.
    """
    cam = np.asarray(camera_world, np.float64)
    phi = np.unwrap(np.arctan2(cam[:, 0], cam[:, 2]))
    steps = np.diff(phi)
    mean = float(steps.mean()) if len(steps) else 0.0
    if not (np.isfinite(mean) and abs(mean) > 0) or np.all(np.abs(steps - mean) <= EVEN_STEPS * abs(mean)):
        return None
    k = np.arange(len(phi))
    out = np.empty((len(u), len(phi)))
    for i, du in enumerate(np.asarray(u).astype(int)):
        j = k + du
        inside = (j >= 0) & (j < len(phi))
        if wrap:            # the step across the turn's end, modulo 360
            d = np.angle(np.exp(1j * (phi[j % len(phi)] - phi)))
        else:               # beyond the image's ends there is no neighbour: any offset
            d = np.where(inside, phi[np.clip(j, 0, len(phi) - 1)] - phi, du * mean)
        out[i] = d / mean
    return out


def shifted(a: np.ndarray, du: int, dv: int, *, wrap: bool) -> np.ndarray:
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


def jump_limit(jump_mm: tuple[float, float], du: float, dv: float) -> float:
    """mm: how far the neighbour at offset (du, dv) may lie; ``jump_mm`` the limits per column and per row step
    (rows may lie far farther apart than columns, or nearer: one limit per pixel of either read every row as a jump)."""
    return max(jump_mm[0] * abs(du), jump_mm[1] * abs(dv))


def members(rel: np.ndarray, jump_mm: tuple[float, float] | None, du: float, dv: float) -> np.ndarray:
    """(H, W) bool: the neighbour at offset (du, dv) is valid and not across a range jump (:func:`jump_limit`)."""
    member = ~np.isnan(rel[..., 0])
    if jump_mm is not None:
        limit = jump_limit(jump_mm, du, dv) ** 2
        with np.errstate(invalid="ignore"):
            member &= ~(np.einsum("...i,...i->...", rel, rel) > limit)
    return member


def fit_window(okp: np.ndarray, rp: np.ndarray, mono: np.ndarray) -> np.ndarray:
    """Quadratic fits of incomplete windows, a plane where the quadratic is not determined.

    Parameters
    ----------
    okp : (n, m) float 0/1 window members; rp : (n, m, 3) their relative coordinates (0 elsewhere).

    Returns
    -------
    (n, 6, 3) coefficients (the plane's three, then zeros), NaN where not even a plane is determined.
    """
    sol, solved = fit_partial(okp, rp, mono, 6)
    lin = ~solved
    if np.any(lin):
        sol_lin, solved_lin = fit_partial(okp[lin], rp[lin], mono[lin, :, :3] if mono.ndim == 3 else mono[:, :3], 3)
        sol[lin] = 0.0
        sol[lin, :3] = sol_lin
        solved[lin] = solved_lin
    sol[~solved] = np.nan
    return sol


#: window members (pixels x offsets) the crease-aware fit holds at once; larger images go in row bands
def fit_partial(ok: np.ndarray, rel: np.ndarray, mono: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Batched least squares on windows with missing neighbours.

    Parameters
    ----------
    ok : (n, m) 0/1 weights of the neighbours.
    rel : (n, m, 3) neighbour coordinates (0 where missing).
    mono : (m, k) monomials, or (n, m, k) each window's own; columns 1 and 2 are u and v.

    Returns
    -------
    coefficients : (n, k, 3), NaN where not solved; solved : (n,) bool, False where ill-conditioned.
    """
    if mono.ndim == 3:                                        # each window its own offsets (uneven columns)
        mat = np.einsum("nm,nma,nmb->nab", ok, mono, mono)
        rhs = np.einsum("nma,nmc->nac", mono, ok[..., None] * rel)
    else:
        outer = (mono[:, :, None] * mono[:, None, :]).reshape(len(mono), k * k)
        mat = (ok @ outer).reshape(-1, k, k)                  # (n, k, k)
        rhs = np.matmul(mono.T, ok[..., None] * rel)          # (n, k, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        solved = np.linalg.cond(mat) < MAX_COND
    out = np.full((len(ok), k, 3), np.nan)
    if np.any(solved):
        out[solved] = np.linalg.solve(mat[solved], rhs[solved])   # (s, k, 3)
    return out, solved


def orient(xu: np.ndarray, xv: np.ndarray, points: np.ndarray, camera_world: np.ndarray) -> np.ndarray:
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


#: rows per thread below which the filter fit runs in one thread
MIN_ROWS_PER_THREAD = 64


def in_threads(fit: Callable[[np.ndarray], np.ndarray], pts: np.ndarray, halo: int,
                min_bands: int = 1) -> np.ndarray:
    """``fit`` of equal row bands with ``halo`` rows of context each side, in threads.

    At least one band per core (bands of at least ``MIN_ROWS_PER_THREAD`` rows) and at
    least ``min_bands``; one band per core runs at a time.  numpy releases the GIL in its
    array loops, so the bands run in parallel; rows do not wrap and a pixel's fit reaches
    ``halo`` rows, so the bands give the whole image's result.
    """
    h = pts.shape[0]
    cores = thread_count()
    n = max(1, min_bands, min(cores, h // MIN_ROWS_PER_THREAD))
    if n == 1:
        return fit(pts)
    edges = np.linspace(0, h, n + 1).astype(int)

    def one(i: int) -> np.ndarray:
        r0, r1 = edges[i], edges[i + 1]
        a, b = max(0, r0 - halo), min(h, r1 + halo)
        return fit(pts[a:b])[r0 - a:r1 - a]

    with ThreadPoolExecutor(min(cores, n)) as pool:
        return np.concatenate(list(pool.map(one, range(n))), axis=0)
