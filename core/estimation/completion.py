"""Radiosity of completed geometry: the unscanned back sides that scanned patches see (beyond the paper).

Rays from scanned patches that first meet the *back* of a patch (``geom.back_form_factors``, a
sheet's unscanned side) meet a completed back side c (:mod:`core.scene.completion`): coincident,
facing the other way, with the albedo of the nearest scanned patch facing the same way (iterated
with the estimate) and radiosity ``B_c(p_i) = rho_c (H_c(p_i) + G_c)`` under patch i's light
position.  Patch i gathers ``sum_c Fb_ic B_c(p_i)`` besides ``sum_j F_ij B_j``; where that exceeds
:data:`RELIED_SHARE` of ``H_i + G_i`` its pixels relied on completed geometry.
docs/estimation.md, "Sheets, open meshes and unseen surfaces".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from core.indexing import take_rows
from core.scene import SessionGeometry
from core.scene.completion import MIN_SIDE_VIEW, Completion, completion, side_light_positions

__all__ = ["MIN_SIDE_VIEW", "RELIED_SHARE", "SIDE_BOUNCES", "Completion", "completion", "completion_terms",
           "light_part", "relied", "side_radiosity_gather", "side_radiosity_gather_many"]

#: sweeps of the completed sides' radiosity among themselves
SIDE_BOUNCES = 8
#: a patch relied on completed geometry when that part exceeds this share of its H + G
RELIED_SHARE = 0.01


@dataclass
class _LightPart:
    """One light's completed-side terms for the rows referred to it."""

    f_rows: sp.csr_matrix     # (R, C) f_in of the rows
    h_entry: np.ndarray       # (nnz,) H_c(p_i) per entry (shadowed)
    h_own: np.ndarray         # (C,) H_c from the rows' mean light position seen from c (for G_c)


def light_part(geom: SessionGeometry, comp: Completion, light: int, rows: np.ndarray,
               lit_by: np.ndarray | None = None) -> _LightPart:
    """Shadow rays of the completed sides from the rows' light positions (geometry only: cached by the caller).

    ``lit_by``: the patches whose light positions light the sides among themselves (default ``rows``;
    every patch makes a row's terms independent of which other rows are asked).
    """
    pos = geom.patch_light_positions(light)
    src = rows if lit_by is None else lit_by
    f_rows = comp.f_in[rows]
    r = np.repeat(np.arange(rows.shape[0]), np.diff(f_rows.indptr))
    c = comp.sides[f_rows.indices]
    h_entry = geom.irradiance(geom.patch_centroids[c], -geom.patch_normals[c], pos[rows][r], shadows=True)
    # a side's own observation was taken with the light on the scanned side: its radiosity
    # among the sides is taken under the light as the rows that see it have it (F-weighted mean;
    # a side only other sides see, as those sides have it)
    p_side = side_light_positions(comp.f_in[src], pos[src], comp.f_back, geom.patch_areas[comp.sides])
    s = comp.sides
    h_own = geom.irradiance(geom.patch_centroids[s], -geom.patch_normals[s], p_side, shadows=True)
    return _LightPart(f_rows, h_entry, h_own)


def side_radiosity_gather(comp: Completion, part: _LightPart, rho: np.ndarray, b_obs: np.ndarray,
                          h_obs: np.ndarray, trusted: np.ndarray) -> np.ndarray:
    """(R, 3): ``sum_c Fb_ic B_c(p_i)`` for one light's rows.

    Parameters
    ----------
    rho : (P, 3) current albedo of every scanned patch (filled).
    b_obs, h_obs, trusted : (P, 3), (P,), (P,) this light's observed radiosity,
        observed direct irradiance and trust of the scanned patches.
    """
    return side_radiosity_gather_many(comp, [part], rho, b_obs[None], h_obs[None], trusted[None])[0]


def side_radiosity_gather_many(comp: Completion, parts: list[_LightPart], rho: np.ndarray, b_obs: np.ndarray,
                               h_obs: np.ndarray, trusted: np.ndarray, which=None) -> list[np.ndarray]:
    """:func:`side_radiosity_gather` of L lights at once (their sweeps share the sparse products; the
    same values): ``parts`` (L,); ``b_obs`` (k, P, 3), ``h_obs`` and ``trusted`` (k, P) of k >= L lights,
    ``which`` (L,) the parts' lights among them (default all k).  Returns (R_l, 3) each."""
    which = np.arange(len(parts)) if which is None else np.asarray(which, np.intp)
    seen = [n for n, p in enumerate(parts) if p.f_rows.nnz]      # rows that see no side gather nothing
    outs = [np.zeros((p.f_rows.shape[0], 3)) for p in parts]
    if seen:
        got = _gather_seen(comp, [parts[n] for n in seen], rho, b_obs, h_obs, trusted, which[seen])
        for n, o in zip(seen, got, strict=True):
            outs[n] = o
    return outs


def _gather_seen(comp: Completion, parts: list[_LightPart], rho: np.ndarray, b_obs: np.ndarray,
                 h_obs: np.ndarray, trusted: np.ndarray, which: np.ndarray) -> list[np.ndarray]:
    """:func:`side_radiosity_gather_many` of parts whose rows see a completed side."""
    n_l = len(parts)
    rho_c = rho[comp.neighbour][:, None]                                     # (C, 1, 3)
    cols, f_front = comp.front_cols       # only the scanned patches the sides see (speed)
    at = (which[:, None], cols[None, :])
    b_scanned = np.where(trusted[at][..., None], b_obs[at], rho[cols] * h_obs[at][..., None])  # (L, K, 3)
    from_scanned = (f_front @ b_scanned.transpose(1, 0, 2).reshape(cols.shape[0], 3 * n_l)).reshape(-1, n_l, 3)
    h_own = np.stack([p.h_own for p in parts], axis=1)[..., None]           # (C, L, 1)
    b_c = rho_c * (h_own + from_scanned)
    for _ in range(SIDE_BOUNCES):   # the completed sides light each other (Jacobi sweeps)
        b_c = rho_c * (h_own + from_scanned + (comp.f_back @ b_c.reshape(-1, 3 * n_l)).reshape(b_c.shape))
    g_c = from_scanned + (comp.f_back @ b_c.reshape(-1, 3 * n_l)).reshape(b_c.shape)
    rho_c = rho_c[:, 0]
    outs = []
    for li, part in enumerate(parts):
        j = part.f_rows.indices
        contrib = part.f_rows.data[:, None] * take_rows(rho_c, j) * (part.h_entry[:, None] + take_rows(g_c[:, li], j))
        rows = np.repeat(np.arange(part.f_rows.shape[0]), np.diff(part.f_rows.indptr))
        out = np.zeros((part.f_rows.shape[0], 3))
        for ch in range(3):
            out[:, ch] = np.bincount(rows, weights=contrib[:, ch], minlength=out.shape[0])
        outs.append(out)
    return outs


def completion_terms(geom: SessionGeometry, lights, obs: tuple, terms: list, memo: dict):
    """``extra(t, rho)``: the irradiance each row of a :class:`core.estimation.gather.LightTerms` ``t``
    gathers from completed sides under albedo ``rho`` (P, 3) (None without any), and the completion.

    ``memo["completion"]``: the :func:`completion` of these rows (computed by the caller); the
    shadow rays per light are kept in ``memo`` too.  ``lights``: the captured candidates (k,),
    ``obs``: :func:`core.estimation.observations.patch_observations`.
    """
    b_obs, h_obs, usable, score, trusted = obs
    comp = memo["completion"]
    if comp is None:
        return None, None
    parts = {}
    for t in terms:
        key = ("completion", t.light_index)
        cached = memo.get(key)
        if cached is None or not np.array_equal(cached[0], t.rows):
            memo[key] = cached = (t.rows, light_part(geom, comp, lights[t.light_index], t.rows))
        parts[t.light_index] = cached[1]
    last: dict = {}

    def extra(t, rho: np.ndarray) -> np.ndarray:
        if last.get("rho") is not rho:      # every light's at once for this albedo (one set of sweeps)
            which = [u.light_index for u in terms]
            outs = side_radiosity_gather_many(comp, [parts[i] for i in which], rho, b_obs, h_obs, trusted, which)
            last.update(rho=rho, out={id(u): o for u, o in zip(terms, outs, strict=True)})
        return last["out"][id(t)]
    return extra, comp


def relied(share: np.ndarray) -> np.ndarray:
    """(P,) bool: patches whose completed part exceeds :data:`RELIED_SHARE` of their H + G (NaN: no)."""
    return np.nan_to_num(share) > RELIED_SHARE
