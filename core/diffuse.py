"""Diffuse albedo: the paper's radiosity estimate, the conventional one, and a refinement.

METHOD.md, "Diffuse albedo with interreflections".  For patch i (a quad of
four neighbouring valid pixels) observed diffuse-only under light l:

    R_i = B_i / (H_i + sum_j F_ij B_j)                      (eq. 6)

**One light position per patch.**  The light moves with the head, so every
column was lit from another world position.  Patch i's quantities all refer
to ``p_i``, the mean of light l's positions at the patch's two columns:

- ``H_i``: the direct irradiance of the patch centroid (estimated patch
  normal) from ``p_i``;
- ``B_i``: pi times the mean of its four pixel values (radiosity of a
  Lambertian surface), brought from the pixels' own light positions to
  ``p_i`` by Lambert's law (eq. 7): times ``H_i / H_i^obs`` with ``H_i^obs``
  the mean direct irradiance of the corners at their own columns;
- ``B_j`` of every patch j that i sees: observed (pi times the mean of j's
  pixel values in texture l, at j's own columns) and converted to ``p_i`` by
  eq. 7, ``B_j * H_j(p_i) / H_j^obs``, with ``H_j(p_i)`` the direct
  irradiance of j from ``p_i`` including the cast shadow (one ray per
  form-factor entry); 0 where ``p_i`` is behind j or shadowed, and 0 where j
  was unlit when observed (eq. 7 cannot scale a value without a direct part).

**Which observation.**  A patch is usable under light l when its four
corners are P_diff there.  ``combine="least-specular"`` (default) uses the
one light with the largest theta (the smallest angle between V and the mirror
direction over the corners is largest: farthest from any highlight);
``combine="median"`` estimates under every usable light and takes the
per-channel median (robust to one specular or noisy outlier, at k times the
cost).  Per-pixel albedo is the mean over the patches sharing the pixel;
pixels without a usable patch fall back to the conventional estimate.

**Conventional** (the paper's comparison): ``rho = pi v d^2 / (I cos theta_i)``
per P_diff pixel, combined over lights the same way; no interreflection.

**Refined** (beyond the paper): eq. 7 also scales the interreflected part of
``B_j``, and drops neighbours that are shadowed.  The refinement predicts
the neighbours' radiosity under the exact position ``p_i`` from the current
albedo, ``B_j(p_i) = rho_j (H_j(p_i) + G_j)`` with ``G_j`` the irradiance j
gathers from the rest of the object (solved per light,
``G = A + F (rho G)``, ``A_i = sum_j F_ij rho_j H_j(p_i)``), re-estimates
``rho_i = B_i / (H_i + G_i)`` and iterates to a fixed point.
"""

from __future__ import annotations

from collections.abc import Generator
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp

from core.classify import Classification
from core.errors import InvalidInput
from core.geometry import SessionGeometry
from core.progress import Progress

METHODS = ("radiosity", "conventional", "refined")
COMBINES = ("brightest", "least-specular", "median")
#: form-factor entries whose shadow rays go to embree at once
ENTRY_CHUNK = 1 << 20
#: codes of :attr:`DiffuseResult.source`
SRC_NONE, SRC_PATCH, SRC_CONVENTIONAL = 0, 1, 2


@dataclass
class LightGeometry:
    """Per-pixel geometry of one light in its own column positions.

    Attributes
    ----------
    cos_i : (H, W) float64, N.L (NaN where no normal).
    d : (H, W) float64 mm, distance to the light.
    h : (H, W) float64, direct irradiance ``I max(0, N.L) / d^2``, 0 where shadowed.
    """

    cos_i: np.ndarray
    d: np.ndarray
    h: np.ndarray


def light_geometry(geom: SessionGeometry, light: int, shadowed: np.ndarray) -> LightGeometry:
    """Direct irradiance of every pixel from ``light`` at its column's position.

    Parameters
    ----------
    shadowed : (H, W) bool, the cast shadows (from the classification).
    """
    lvec, d = geom.rig.light_vectors(geom.points, light)
    cos = np.einsum("hwi,hwi->hw", geom.normals, lvec)
    with np.errstate(invalid="ignore"):
        h = np.where((cos > 0) & ~shadowed, geom.rig.light_intensity * cos / np.square(d), 0.0)
    return LightGeometry(cos, d, np.nan_to_num(h))


@dataclass
class DiffuseResult:
    """Output of :func:`estimate_diffuse`.

    Attributes
    ----------
    albedo : (H, W, 3) float64 rho; NaN where nothing could be estimated.
    patch_albedo : (P, 3) float64 per patch (NaN where the patch had no usable observation).
    source : (H, W) uint8: SRC_PATCH (from patches), SRC_CONVENTIONAL (fallback), SRC_NONE.
    conventional : (H, W, 3) float64, the conventional estimate (always computed).
    iterations : fixed-point iterations of the refinement (0 otherwise).
    entries : form-factor entries converted (one shadow ray each).
    """

    albedo: np.ndarray
    patch_albedo: np.ndarray
    source: np.ndarray
    conventional: np.ndarray
    iterations: int = 0
    entries: int = 0
    info: dict = field(default_factory=dict)


def _combine(values: np.ndarray, score: np.ndarray, combine: str) -> np.ndarray:
    """Combine (k, n, 3) estimates (NaN: unusable) over the first axis.

    ``least-specular`` takes the one with the highest ``score`` (k, n);
    ``median`` the per-channel median of the usable ones.
    """
    ok = np.isfinite(values).all(-1)
    if values.shape[0] == 0:
        return np.full(values.shape[1:], np.nan)
    if combine == "median":
        out = np.full(values.shape[1:], np.nan)
        any_ok = ok.any(0)
        with np.errstate(invalid="ignore"):
            out[any_ok] = np.nanmedian(np.where(ok[..., None], values, np.nan)[:, any_ok], axis=0)
        return out
    s = np.where(ok, score, -np.inf)
    best = np.argmax(s, axis=0)
    out = np.take_along_axis(values, best[None, :, None], axis=0)[0]
    out[~ok.any(0)] = np.nan
    return out


def conventional(textures: np.ndarray, lg: list[LightGeometry], cls: Classification,
                 combine: str = "brightest") -> np.ndarray:
    """Conventional albedo ``pi v / (I cos theta_i / d^2)`` from P_diff observations.

    Parameters
    ----------
    textures : (k, H, W, 3) float pixel values.
    lg : k per-light geometries.

    Returns
    -------
    (H, W, 3) float64; NaN where no P_diff observation exists.
    """
    k = textures.shape[0]
    h, w = cls.diffuse.shape[1:]
    est = np.full((k, h * w, 3), np.nan)
    for i in range(k):
        ok = (cls.diffuse[i] & (lg[i].h > 0)).ravel()
        est[i, ok] = np.pi * textures[i].reshape(-1, 3)[ok] / lg[i].h.ravel()[ok, None]
    if combine == "least-specular":
        score = np.nan_to_num(cls.theta_deg.reshape(k, -1), nan=-1.0)
    else:
        score = np.stack([g.h.ravel() for g in lg]) if k else np.zeros((0, h * w))
    return _combine(est, score, combine).reshape(h, w, 3)


@dataclass
class _LightTerms:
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
        out[s:e] = geom.irradiance(geom.patch_centroids[j], geom.patch_normals[j],
                                   light_pos_rows[rows[s:e]], shadows=True)
    return out


def _patch_observations(geom: SessionGeometry, textures: np.ndarray, lg: list[LightGeometry],
                        cls: Classification, combine: str
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per light and patch: observed B (k, P, 3), H^obs (k, P), usable (k, P), score (k, P), trusted (k, P).

    ``usable``: the four corners are P_diff and lit.  ``trusted``: no corner
    is P_spec or saturated (its value is diffuse radiosity).  ``score``
    ranks usable observations: the smallest corner theta for
    ``least-specular``, the smallest corner direct irradiance otherwise.
    """
    k = textures.shape[0]
    pp = geom.patch_pixels
    P = geom.n_patches
    b_obs = np.empty((k, P, 3))
    h_obs = np.empty((k, P))
    usable = np.empty((k, P), bool)
    trusted = np.empty((k, P), bool)
    score = np.empty((k, P))
    for i in range(k):
        h = lg[i].h.ravel()[pp]
        b_obs[i] = np.pi * textures[i].reshape(-1, 3)[pp].mean(axis=1)
        h_obs[i] = h.mean(axis=1)
        usable[i] = cls.diffuse[i].ravel()[pp].all(axis=1) & (h > 0).all(axis=1)
        trusted[i] = ~(cls.specular[i] | cls.saturated[i]).ravel()[pp].any(axis=1)
        if combine == "least-specular":
            score[i] = np.nan_to_num(cls.theta_deg[i].ravel()[pp], nan=-1.0).min(axis=1)
        else:
            score[i] = h.min(axis=1)
    return np.nan_to_num(b_obs), h_obs, usable, score, trusted


def _light_terms(geom: SessionGeometry, F: sp.csr_matrix, li: int, light: int, rows: np.ndarray,
                 b_obs: np.ndarray, h_obs: np.ndarray, trusted: np.ndarray, positions: np.ndarray,
                 neighbours: str) -> _LightTerms:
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
    return _LightTerms(li, rows, b_obs[li, rows] * ratio[:, None], ratio, h_self, f_sub, h_new, src)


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
            d2 = np.sum(np.square(positions[l, j] - p), axis=1)
            d2[~(trusted[l, j] & (h_obs[l, j] > 0))] = np.inf
            better = d2 < best
            best[better] = d2[better]
            out[s:e][better] = l
    return out


def _paper_gather(t: _LightTerms, b_obs: np.ndarray, h_obs: np.ndarray) -> np.ndarray:
    """sum_j F_ij B_j(p_i), each B_j converted from its observation to p_i by eq. 7; (R, 3)."""
    j = t.f_sub.indices
    hold = h_obs[t.src, j]
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where((hold > 0) & (t.h_new > 0), t.h_new / np.where(hold > 0, hold, 1.0), 0.0)
    return _row_sums(t, (t.f_sub.data * scale)[:, None] * b_obs[t.src, j])


def _row_sums(t: _LightTerms, contrib: np.ndarray) -> np.ndarray:
    """(R, 3): per-row sums of per-entry (nnz, 3) contributions."""
    w = sp.csr_matrix((np.ones(contrib.shape[0]), t.f_sub.indices, t.f_sub.indptr), shape=t.f_sub.shape)
    rows = np.repeat(np.arange(w.shape[0]), np.diff(w.indptr))
    out = np.zeros((w.shape[0], contrib.shape[1]))
    for c in range(contrib.shape[1]):
        out[:, c] = np.bincount(rows, weights=contrib[:, c], minlength=w.shape[0])
    return out


def _ratio(b_self: np.ndarray, h_self: np.ndarray, gathered: np.ndarray) -> np.ndarray:
    den = h_self[:, None] + gathered
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, b_self / np.where(den > 0, den, 1.0), np.nan)


def estimate_diffuse(geom: SessionGeometry, cls: Classification, textures: np.ndarray,
                     F: sp.csr_matrix | None, method: str = "radiosity", *, combine: str = "brightest",
                     neighbours: str = "nearest", sharp: bool = True, tol: float = 1e-4, max_iter: int = 30,
                     reuse: dict | None = None) -> Generator[Progress, None, DiffuseResult]:
    """Job: per-pixel diffuse albedo.

    Parameters
    ----------
    geom : session geometry.
    cls : classification of the k textures.
    textures : (k, H, W, 3) float pixel values, in the order of ``cls.lights``.
    F : (P, P) csr form factors (not needed for ``conventional``).
    method : ``radiosity`` (the paper's eq. 6 with eq. 7 conversions),
        ``conventional`` or ``refined``.
    combine : ``least-specular`` or ``median`` (see the module docstring).
    neighbours : ``nearest``: each neighbour's B_j comes from the captured
        texture whose light position, when j was observed, is nearest p_i
        (eq. 7 then converts least); ``same``: from patch i's own texture.
    sharp : evaluate eq. 6 per corner pixel with the pixel's own B and H and
        the patch's gathered irradiance, then average over the patches
        sharing the pixel (keeps albedo detail finer than a patch); False
        averages the patches' R_i as the paper does.
    tol, max_iter : stop the refinement when no albedo changes by more than
        ``tol`` in a sweep, or after ``max_iter`` sweeps.
    reuse : a dict the caller keeps between calls on the same ``geom``, ``cls``
        and ``F`` with other ``textures`` (keyword only): the per-light
        geometry and each light's patch rows, eq. 7 factors and shadow rays
        depend on geometry and classification alone, so they are computed on
        the first call and reused (the results are the same as without it).

    Yields
    ------
    Progress("diffuse", done, total).
    """
    if method not in METHODS:
        raise InvalidInput(f"unknown method {method!r}: use one of {', '.join(METHODS)}")
    if combine not in COMBINES:
        raise InvalidInput(f"unknown combine {combine!r}: use one of {', '.join(COMBINES)}")
    k = textures.shape[0]
    memo = _memo(reuse, cls, F, method, combine, neighbours)
    if "lg" not in memo:
        memo["lg"] = [light_geometry(geom, light, cls.shadowed[i]) for i, light in enumerate(cls.lights)]
    lg = memo["lg"]
    conv = conventional(textures, lg, cls, combine)
    yield Progress("diffuse", 0, k + 1)
    if method == "conventional":
        patch = geom.to_patches(conv)
        src = np.where(np.isfinite(conv).all(-1), SRC_CONVENTIONAL, SRC_NONE).astype(np.uint8)
        yield Progress("diffuse", k + 1, k + 1)
        return DiffuseResult(conv, patch, src, conv)
    if F is None:
        raise InvalidInput(f"method {method!r} needs the form factors")
    b_obs, h_obs, usable, score, trusted = _patch_observations(geom, textures, lg, cls, combine)
    P = geom.n_patches
    positions = np.stack([geom.patch_light_positions(light) for light in cls.lights])   # (k, P, 3)
    if combine != "median":
        best = np.argmax(np.where(usable, score, -np.inf), axis=0)
        has = usable.any(0)
        rows_of = [np.nonzero(has & (best == i))[0] for i in range(k)]
    else:
        rows_of = [np.nonzero(usable[i])[0] for i in range(k)]
    terms: list[_LightTerms] = []
    est = np.full((k, P, 3), np.nan)
    gath = np.full((k, P, 3), np.nan)
    entries = 0
    for i, light in enumerate(cls.lights):
        rows = rows_of[i]
        if rows.size:
            t = memo.get(("terms", i))
            if t is not None and np.array_equal(t.rows, rows):
                t = replace(t, b_self=b_obs[i, rows] * t.conv[:, None])
            else:
                t = _light_terms(geom, F, i, light, rows, b_obs, h_obs, trusted, positions, neighbours)
                memo[("terms", i)] = t
            entries += t.h_new.shape[0]
            gath[i, rows] = _paper_gather(t, b_obs, h_obs)
            est[i, rows] = _ratio(t.b_self, t.h_self, gath[i, rows])
            terms.append(t)
        yield Progress("diffuse", i + 1, k + 1)
    score_p = np.where(usable, score, -np.inf)
    patch = _combine(est, score_p, combine)
    iterations = 0
    if method == "refined":
        patch, iterations = _refine(terms, est, gath, score_p, combine, patch, geom.to_patches(conv),
                                    b_obs, h_obs, trusted, tol, max_iter)
    if sharp:
        albedo, patch = _sharp(geom, textures, lg, gath, score_p, combine)
    else:
        albedo = geom.to_pixels(patch)
    src = np.where(np.isfinite(albedo).all(-1), SRC_PATCH, SRC_NONE).astype(np.uint8)
    fill = (src == SRC_NONE) & np.isfinite(conv).all(-1)
    albedo[fill] = conv[fill]
    src[fill] = SRC_CONVENTIONAL
    yield Progress("diffuse", k + 1, k + 1)
    return DiffuseResult(albedo, patch, src, conv, iterations, entries)


def _memo(reuse: dict | None, cls: Classification, F, *settings) -> dict:
    """The part of ``reuse`` that belongs to this classification, form factors and settings (emptied otherwise)."""
    if reuse is None:
        return {}
    refs = reuse.get("refs")
    if refs is None or refs[0] is not cls or refs[1] is not F or refs[2] != settings:
        reuse.clear()
        reuse["refs"] = (cls, F, settings)
    return reuse


def _fill_rho(patch: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Albedo for every patch (for predictions): the estimate, else the fallback, else the median."""
    rho = np.where(np.isfinite(patch), patch, fallback)
    med = np.nanmedian(rho, axis=0) if np.isfinite(rho).any() else np.zeros(3)
    return np.clip(np.where(np.isfinite(rho), rho, np.nan_to_num(med)), 0.0, 1.0)


def refined_gather(t: _LightTerms, rho: np.ndarray, b_obs: np.ndarray, h_obs: np.ndarray,
                   trusted: np.ndarray) -> np.ndarray:
    """sum_j F_ij B_j(p_i) with the neighbours' direct part re-predicted at p_i.

    ``B_j(p_i) = B_j^obs + rho_j (H_j(p_i) - H_j^obs)``: the observed
    radiosity with its direct part moved exactly to the new light position
    (shadow included) using the current albedo, the interreflected part kept
    as observed.  Where j's observation is not trusted (a specular or
    saturated corner), only the predicted direct part ``rho_j H_j(p_i)``.

    Returns
    -------
    (R, 3) float64.
    """
    j = t.f_sub.indices
    ok = trusted[t.src, j]
    base = np.where(ok[:, None], b_obs[t.src, j] - rho[j] * h_obs[t.src, j][:, None], 0.0)
    return _row_sums(t, t.f_sub.data[:, None] * np.maximum(base + rho[j] * t.h_new[:, None], 0.0))


def _refine(terms: list[_LightTerms], est0: np.ndarray, gath: np.ndarray, score_p: np.ndarray, combine: str,
            patch: np.ndarray, fallback: np.ndarray, b_obs: np.ndarray, h_obs: np.ndarray,
            trusted: np.ndarray, tol: float, max_iter: int) -> tuple[np.ndarray, int]:
    """Fixed point of ``rho_i = B_i / (H_i + G_i(rho))`` with :func:`refined_gather`."""
    est = est0.copy()
    it = 0
    for it in range(1, max_iter + 1):
        rho = _fill_rho(patch, fallback)
        for t in terms:
            i = t.light_index
            gath[i, t.rows] = refined_gather(t, rho, b_obs, h_obs, trusted)
            est[i, t.rows] = _ratio(t.b_self, t.h_self, gath[i, t.rows])
        new = _combine(est, score_p, combine)
        change = float(np.nanmax(np.abs(new - patch), initial=0.0)) if np.isfinite(new).any() else 0.0
        patch = new
        if change <= tol:
            break
    return patch, it


def _sharp(geom: SessionGeometry, textures: np.ndarray, lg: list[LightGeometry], gath: np.ndarray,
           score_p: np.ndarray, combine: str) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 6 per (patch, corner): ``pi v_x / (h_x + G_i)``, combined over lights, averaged per pixel.

    Returns
    -------
    albedo : (H, W, 3); patch : (P, 3), the mean of each patch's corner values.
    """
    k, P = gath.shape[:2]
    pp = geom.patch_pixels.ravel()                                  # (P*4,)
    vals = np.full((k, P * 4, 3), np.nan)
    for i in range(k):
        g = np.repeat(gath[i], 4, axis=0)                           # (P*4, 3)
        ok = np.isfinite(g).all(-1)
        v = textures[i].reshape(-1, 3)[pp[ok]]
        den = lg[i].h.ravel()[pp[ok], None] + g[ok]
        with np.errstate(invalid="ignore", divide="ignore"):
            vals[i, ok] = np.where(den > 0, np.pi * v / den, np.nan)
    corner = _combine(vals, np.repeat(score_p, 4, axis=1), combine)  # (P*4, 3)
    patch = corner.reshape(P, 4, 3).mean(axis=1)
    okc = np.isfinite(corner).all(-1)
    h, w = geom.shape
    num = np.zeros((h * w, 3))
    for c in range(3):
        num[:, c] = np.bincount(pp[okc], weights=corner[okc, c], minlength=h * w)
    den = np.bincount(pp[okc], minlength=h * w).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        albedo = np.where(den[:, None] > 0, num / np.where(den > 0, den, 1.0)[:, None], np.nan)
    return albedo.reshape(h, w, 3), patch
