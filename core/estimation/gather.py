"""The irradiance a patch gathers from the rest of the object under one light (eq. 6, 7), and the refinement.

Each patch's quantities refer to one light position ``p_i``; the neighbours'
observed radiosity is converted to it by eq. 7 (``docs/estimation.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from core.estimation.observations import combine_over_lights
from core.indexing import take_pairs, take_rows
from core.scene import SessionGeometry

#: form-factor entries whose shadow rays go to embree at once
ENTRY_CHUNK = 1 << 20


@dataclass
class LightTerms:
    """Everything one light contributes to the patch estimate (rows: patches referred to it)."""

    light_index: int          # position in the classification's lights
    rows: np.ndarray          # (R,) patches whose quantities refer to this light's p_i
    b_self: np.ndarray        # (R, 3) B_i brought to p_i
    conv: np.ndarray          # (R,) eq. 7 factor H_i / H_i^obs that brings B_i to p_i
    h_self: np.ndarray        # (R,) H_i at p_i
    f_sub: sp.csr_matrix      # (R, P) form factors of the rows
    h_new: np.ndarray         # (nnz,) H_j(p_i) per entry of f_sub (with shadows)
    src: np.ndarray           # (nnz,) light index of the observation of j used for the entry


def entry_irradiance(geom: SessionGeometry, f_sub: sp.csr_matrix, light_pos_rows: np.ndarray,
                     chunk: int = ENTRY_CHUNK) -> np.ndarray:
    """Direct irradiance of patch j from row i's light position, for every entry (i, j).

    Parameters
    ----------
    f_sub : (R, P) csr, rows of the form-factor matrix.
    light_pos_rows : (R, 3) mm, the light position each row refers to.

    Returns
    -------
    (nnz,) float64 aligned with ``f_sub.data``; 0 where the light is behind j or shadowed.
    """
    counts = np.diff(f_sub.indptr)
    rows = np.repeat(np.arange(f_sub.shape[0]), counts)
    cols = f_sub.indices
    out = np.empty(cols.shape[0])
    for s in range(0, cols.shape[0], chunk):
        e = min(cols.shape[0], s + chunk)
        j = cols[s:e]
        out[s:e] = geom.irradiance(take_rows(geom.patch_centroids, j), take_rows(geom.patch_normals, j),
                                   take_rows(light_pos_rows, rows[s:e]), shadows=True)
    return out


def light_terms(geom: SessionGeometry, F: sp.csr_matrix, li: int, light: int, rows: np.ndarray,
                 b_obs: np.ndarray, h_obs: np.ndarray, trusted: np.ndarray, positions: np.ndarray,
                 neighbours: str) -> LightTerms:
    """Entries of the rows referred to light ``li`` and which observation of each neighbour they use."""
    pos = positions[li, rows]
    h_self = geom.irradiance(geom.patch_centroids[rows], geom.patch_normals[rows], pos, shadows=False)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(h_obs[li, rows] > 0, h_self / np.where(h_obs[li, rows] > 0, h_obs[li, rows], 1.0), 0.0)
    f_sub = F[rows]
    h_new = entry_irradiance(geom, f_sub, pos)
    src = np.full(f_sub.indices.shape[0], li, np.int64)
    if neighbours == "nearest" and positions.shape[0] > 1:
        src = _nearest_observation(f_sub, pos, positions, h_obs, trusted, li)
    return LightTerms(li, rows, b_obs[li, rows] * ratio[:, None], ratio, h_self, f_sub, h_new, src)


def _nearest_observation(f_sub: sp.csr_matrix, pos_rows: np.ndarray, positions: np.ndarray, h_obs: np.ndarray,
                         trusted: np.ndarray, default: int, chunk: int = ENTRY_CHUNK) -> np.ndarray:
    """Per entry (i, j): the captured light whose position when j was observed is nearest ``p_i``.

    Only observations where j was lit and trusted (diffuse radiosity) compete;
    ``default`` where there is none.  Eq. 7 then has the least to convert.
    """
    rows = np.repeat(np.arange(f_sub.shape[0]), np.diff(f_sub.indptr))
    cols = f_sub.indices
    out = np.full(cols.shape[0], default, np.int64)
    for s in range(0, cols.shape[0], chunk):
        e = min(cols.shape[0], s + chunk)
        j, p = cols[s:e], pos_rows[rows[s:e]]
        best = np.full(e - s, np.inf)
        for l in range(positions.shape[0]):
            m = np.nonzero(trusted[l][j] & (h_obs[l][j] > 0))[0]        # the competing entries only
            d2 = np.sum(np.square(take_rows(positions[l], j[m]) - take_rows(p, m)), axis=1)
            better = d2 < best[m]
            best[m[better]] = d2[better]
            out[s + m[better]] = l
    return out


def paper_gather(t: LightTerms, b_obs: np.ndarray, h_obs: np.ndarray) -> np.ndarray:
    """sum_j F_ij B_j(p_i), each B_j converted from its observation to p_i by eq. 7; (R, 3)."""
    j = t.f_sub.indices
    hold = take_pairs(h_obs, t.src, j)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where((hold > 0) & (t.h_new > 0), t.h_new / np.where(hold > 0, hold, 1.0), 0.0)
    return _row_sums(t, (t.f_sub.data * scale)[:, None] * take_pairs(b_obs, t.src, j))


def _row_sums(t: LightTerms, contrib: np.ndarray) -> np.ndarray:
    """(R, 3): per-row sums of per-entry (nnz, 3) contributions."""
    rows = np.repeat(np.arange(t.f_sub.shape[0]), np.diff(t.f_sub.indptr))
    out = np.zeros((t.f_sub.shape[0], contrib.shape[1]))
    for c in range(contrib.shape[1]):
        out[:, c] = np.bincount(rows, weights=contrib[:, c], minlength=t.f_sub.shape[0])
    return out


def albedo_ratio(b_self: np.ndarray, h_self: np.ndarray, gathered: np.ndarray) -> np.ndarray:
    den = h_self[:, None] + gathered
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, b_self / np.where(den > 0, den, 1.0), np.nan)


def fill_rho(patch: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Albedo for every patch (for predictions): the estimate, else the fallback, else the median."""
    rho = np.where(np.isfinite(patch), patch, fallback)
    med = np.nanmedian(rho, axis=0) if np.isfinite(rho).any() else np.zeros(3)
    return np.clip(np.where(np.isfinite(rho), rho, np.nan_to_num(med)), 0.0, 1.0)


@dataclass
class EntryParts:
    """The parts of :func:`refined_gather` that do not change with the albedo (per entry of one LightTerms).

    ``bo`` (nnz, 3): B_j^obs where trusted, else 0; ``dh`` (nnz, 1) or (nnz, 3): H_j(p_i) minus
    H_j^obs where trusted, plus the shift of j's own gathered irradiance
    (:func:`core.estimation.shift.indirect_shift`) when given.
    """

    rows: np.ndarray
    bo: np.ndarray
    dh: np.ndarray


def entry_parts(t: LightTerms, b_obs: np.ndarray, h_obs: np.ndarray, trusted: np.ndarray,
                shift: np.ndarray | None = None) -> EntryParts:
    j = t.f_sub.indices
    ok = take_pairs(trusted, t.src, j)
    rows = np.repeat(np.arange(t.f_sub.shape[0]), np.diff(t.f_sub.indptr))
    dh = (t.h_new - np.where(ok, take_pairs(h_obs, t.src, j), 0.0))[:, None]
    bo = np.where(ok[:, None], take_pairs(b_obs, t.src, j), 0.0)
    return EntryParts(rows, bo, dh if shift is None else dh + shift)


def refined_gather(t: LightTerms, rho: np.ndarray, b_obs: np.ndarray, h_obs: np.ndarray,
                   trusted: np.ndarray, parts: EntryParts | None = None) -> np.ndarray:
    """sum_j F_ij B_j(p_i) with the neighbours' direct part re-predicted at p_i.

    ``B_j(p_i) = B_j^obs + rho_j (H_j(p_i) - H_j^obs)``: the observed
    radiosity with its direct part moved exactly to the new light position
    (shadow included) using the current albedo, the interreflected part kept
    as observed (or moved too, with the shift in ``parts``).  Where j's observation is not
    trusted (a specular or saturated corner), only the predicted ``rho_j H_j(p_i)`` (and G_j).
    ``parts``: :func:`entry_parts` of ``t`` (computed when not given).

    Returns
    -------
    (R, 3) float64.
    """
    e = entry_parts(t, b_obs, h_obs, trusted) if parts is None else parts
    contrib = t.f_sub.data[:, None] * np.maximum(e.bo + take_rows(rho, t.f_sub.indices) * e.dh, 0.0)
    n = t.f_sub.shape[0]
    out = np.empty((n, 3))
    for c in range(3):
        out[:, c] = np.bincount(e.rows, weights=contrib[:, c], minlength=n)
    return out


def refine(terms: list[LightTerms], est0: np.ndarray, gath: np.ndarray, score_p: np.ndarray, combine: str,
            patch: np.ndarray, fallback: np.ndarray, b_obs: np.ndarray, h_obs: np.ndarray,
            trusted: np.ndarray, tol: float, max_iter: int, extra=None,
            shifts: list[np.ndarray] | None = None) -> tuple[np.ndarray, int]:
    """Fixed point of ``rho_i = B_i / (H_i + G_i(rho))`` with :func:`refined_gather`, from ``patch``.

    ``extra(t, rho) -> (R, 3)``: irradiance from completed geometry added to each row's G.
    ``shifts``: per term, (nnz, 3) shifts of the neighbours' gathered irradiance (or None).
    """
    est = est0.copy()
    parts = [entry_parts(t, b_obs, h_obs, trusted, None if shifts is None else shifts[n])
             for n, t in enumerate(terms)]
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 (the count is returned)
        rho = fill_rho(patch, fallback)
        # one light per patch (brightest, least-specular): its estimate is the combination
        new = np.full_like(patch, np.nan) if combine != "median" else None
        for t, e in zip(terms, parts, strict=True):
            i = t.light_index
            g = refined_gather(t, rho, b_obs, h_obs, trusted, e)
            if extra is not None:
                g += extra(t, rho)
            gath[i, t.rows] = g
            est[i, t.rows] = albedo_ratio(t.b_self, t.h_self, g)
            if new is not None:
                v = est[i, t.rows]
                new[t.rows] = np.where(np.isfinite(v).all(-1, keepdims=True), v, np.nan)
        if new is None:
            new = combine_over_lights(est, score_p, combine)
        change = float(np.nanmax(np.abs(new - patch), initial=0.0)) if np.isfinite(new).any() else 0.0
        patch = new
        if change <= tol:
            break
    return patch, it
