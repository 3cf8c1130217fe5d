"""Estimated maps against ground truth: regions of the image, error statistics, profiles across a fold.

Used by the reproduction report (``reflectscan report``) and usable on any
session whose ``ground_truth/`` holds the true maps.

- :func:`crease_band`: the pixels near a sharp bend of the surface (where
  interreflection is strongest), from the normals.
- :func:`regions`: all, near the crease, far from it, specular estimated
  directly, specular interpolated.
- :func:`map_errors` / :func:`error_table`: median and 90th percentile of the
  relative error, and the median absolute error, per map and region.
- :func:`fold_profile`: a map along the image rows of a band (Fig. 9 and 10).
"""

from __future__ import annotations

import warnings

import numpy as np

from core.estimation.interpolation import ESTIMATED, ROW_SCAN, WINDOW

#: a bend sharper than this between normals two pixels apart is a crease, degrees
CREASE_DEG = 30.0


def _pairs(a: np.ndarray, axis: int, step: int, wrap: bool) -> tuple[np.ndarray, np.ndarray]:
    """``a`` and its neighbour ``step`` pixels on along ``axis`` (wrapping the columns when ``wrap``)."""
    if axis == 1 and wrap:
        return a, np.roll(a, -step, axis=1)
    sl = [slice(None)] * 2
    sl[axis] = slice(0, -step)
    far = [slice(None)] * 2
    far[axis] = slice(step, None)
    pad = np.zeros_like(a)
    out = pad.copy()
    out[tuple(sl)] = a[tuple(far)]
    return a, out


def crease_band(normals: np.ndarray, points: np.ndarray, valid: np.ndarray, *, wrap: bool = False,
                radius_px: int | None = None, angle_deg: float = CREASE_DEG, step: int = 2) -> np.ndarray:
    """(H, W) bool: valid pixels within ``radius_px`` of a concave crease (where interreflection is strongest).

    A crease pixel has a valid neighbour ``step`` pixels away (along the row,
    wrapping around 360 degrees when ``wrap``, or the column) whose normal
    differs by more than ``angle_deg`` and turns towards it (concave:
    ``(x_b - x_a) . (n_b - n_a) < 0``); the outline, whose neighbours are
    invalid, and convex edges are not creases.  ``normals`` (H, W, 3) unit,
    ``points`` (H, W, 3) mm, NaN where unknown; ``radius_px`` defaults to W / 32 (at least 2).
    """
    from scipy import ndimage
    n = np.nan_to_num(np.asarray(normals, dtype=np.float64))
    x = np.nan_to_num(np.asarray(points, dtype=np.float64))
    h, w = valid.shape
    ok = valid & np.isfinite(normals).all(-1) & np.isfinite(points).all(-1)
    cos_t = np.cos(np.deg2rad(angle_deg))
    crease = np.zeros((h, w), bool)
    for axis in (0, 1):
        oka, okb = _pairs(ok, axis, step, wrap)
        na, nb = _pairs(n, axis, step, wrap)
        xa, xb = _pairs(x, axis, step, wrap)
        sharp = oka & okb & (np.einsum("ijk,ijk->ij", na, nb) < cos_t)
        sharp &= np.einsum("ijk,ijk->ij", xb - xa, nb - na) < 0
        crease |= sharp
        crease |= np.roll(sharp, step, axis=axis) if (axis == 1 and wrap) else _shift_back(sharp, axis, step)
    if not crease.any():
        return np.zeros((h, w), bool)
    r = max(2, w // 32) if radius_px is None else int(radius_px)
    if wrap:   # distances across the seam: measure on the image tiled three times along the row
        dist = ndimage.distance_transform_edt(~np.tile(crease, (1, 3)))[:, w:2 * w]
    else:
        dist = ndimage.distance_transform_edt(~crease)
    return valid & (dist <= r)


def _shift_back(m: np.ndarray, axis: int, step: int) -> np.ndarray:
    """``m`` moved ``step`` pixels on along ``axis`` (the neighbour of a flagged pixel is flagged too)."""
    out = np.zeros_like(m)
    sl = [slice(None)] * 2
    sl[axis] = slice(step, None)
    src = [slice(None)] * 2
    src[axis] = slice(0, -step)
    out[tuple(sl)] = m[tuple(src)]
    return out


def regions(valid: np.ndarray, status: np.ndarray | None, near: np.ndarray) -> dict[str, np.ndarray]:
    """Named (H, W) bool masks: all, near crease, far, directly estimated (status 1), interpolated (2, 3)."""
    out = {"all": valid, "near crease": valid & near, "far": valid & ~near}
    if status is not None:
        out["directly estimated"] = valid & (status == ESTIMATED)
        out["interpolated"] = valid & ((status == WINDOW) | (status == ROW_SCAN))
    return out


def _channels(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    return a[..., None] if a.ndim == 2 else a


def map_errors(est: np.ndarray, truth: np.ndarray, mask: np.ndarray, floor: float = 1e-3) -> dict[str, float]:
    """Error of one map on ``mask``.

    ``est`` and ``truth`` are (H, W) or (H, W, C).  Per pixel the relative
    error is ``sum_c |est - truth| / sum_c truth`` (pixels whose true sum is
    below ``floor`` have none); the absolute error is the channel mean of
    ``|est - truth|``.  Pixels where either map is NaN are left out.

    Returns
    -------
    n (pixels compared), rel_n (with a relative error), rel_median, rel_p90
    (fractions), abs_median; NaN where nothing was compared.
    """
    e, t = _channels(est), _channels(truth)
    m = mask & np.isfinite(e).all(-1) & np.isfinite(t).all(-1)
    diff = np.abs(e[m] - t[m])
    tsum = t[m].sum(-1)
    rel = diff.sum(-1)[tsum >= floor] / tsum[tsum >= floor]
    nan = float("nan")
    return {"n": int(m.sum()), "rel_n": int(rel.size),
            "rel_median": float(np.median(rel)) if rel.size else nan,
            "rel_p90": float(np.percentile(rel, 90)) if rel.size else nan,
            "abs_median": float(np.median(diff.mean(-1))) if diff.size else nan}


def error_table(estimates: dict[str, np.ndarray], truth: dict[str, np.ndarray | None],
                masks: dict[str, np.ndarray]) -> list[dict]:
    """One row per map (key of ``estimates`` with a true map) and region: ``map``, ``region`` and :func:`map_errors`."""
    rows = []
    for name, est in estimates.items():
        t = truth.get(name)
        if est is None or t is None:
            continue
        for region, mask in masks.items():
            rows.append({"map": name, "region": region, **map_errors(est, t, mask)})
    return rows


def fold_profile(values: np.ndarray, valid: np.ndarray, band: tuple[float, float] = (0.4, 0.6)) -> np.ndarray:
    """(W, C) median of ``values`` over the rows of ``band`` (fractions of the height), per column.

    The rows of a V-fold's range image cross the crease, so this is the
    paper's albedo along the fold (Fig. 9, 10); NaN where a column has no valid pixel.
    """
    v = _channels(values)
    h = v.shape[0]
    r0, r1 = int(band[0] * h), max(int(band[0] * h) + 1, int(band[1] * h))
    sub = np.where(valid[r0:r1, :, None], v[r0:r1], np.nan)
    out = np.full(sub.shape[1:], np.nan)
    has = np.isfinite(sub).any(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # a column whose channel is all NaN
        med = np.nanmedian(sub[:, has.any(-1)], axis=0)
    out[has.any(-1)] = med
    return out
