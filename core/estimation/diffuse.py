"""Diffuse albedo rho per pixel: the paper's radiosity estimate, the conventional one, and a refinement.

:func:`estimate_diffuse` (a job) solves eq. 6, ``R_i = B_i / (H_i + sum_j F_ij B_j)``, per patch
(a quad of four valid pixels), every quantity brought to the patch's light position ``p_i`` by
eq. 7 (``B = pi * value``; 0 where ``p_i`` is behind j, shadowed, or j was unlit when observed).
``combine``: ``brightest`` (default, the usable light with the largest smallest corner irradiance),
``least-specular`` (largest theta) or ``median`` (per-channel median over usable lights).
``conventional``: ``pi v d^2 / (I cos theta_i)``, no interreflection; ``refined`` (beyond the paper)
moves the neighbours' direct part, ``B_j(p_i) = B_j^obs + rho_j (H_j(p_i) - H_j^obs)``, and what
they gather (:mod:`core.estimation.shift`), with the current albedo, to a fixed point.
Pixels without a usable patch take the conventional estimate.
docs/method.md, "Diffuse albedo: radiosity"; docs/estimation.md, "Which light position, which observation".
"""

from __future__ import annotations

from collections.abc import Generator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np
import scipy.sparse as sp

from core.errors import InvalidInput
from core.estimation import completion as cpl
from core.estimation.classify import Classification
from core.estimation.gather import (
    LightTerms,
    albedo_ratio,
    fill_rho,
    light_terms,
    paper_gather,
    refine,
    refined_gather,
)
from core.estimation.observations import (
    LightGeometry,
    Observed,
    combine_over_lights,
    observe,
)
from core.estimation.shift import DEFAULT_SAMPLES, indirect_shift
from core.indexing import take_rows
from core.progress import Progress
from core.scene import SessionGeometry

#: the first is the default (``refined``: the paper's ``radiosity`` form over-corrects, docs/estimation.md)
METHODS = ("refined", "radiosity", "conventional")
DEFAULT_METHOD = METHODS[0]
COMBINES = ("brightest", "least-specular", "median")
#: codes of :attr:`DiffuseResult.source`
SRC_NONE, SRC_PATCH, SRC_CONVENTIONAL = 0, 1, 2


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
    completed : (H, W) bool, pixels whose estimate relied on completed geometry (back sides,
        :mod:`core.estimation.completion`, or boundary strips); None without completed geometry.
    info : ``completed_sides`` (back sides completed), ``strip_patches`` (patches with boundary
        strips), ``completed_patches`` (patches that relied), ``unseen_shadows`` (pixel
        observations left out as in a shadow the mesh does not cast, :func:`pixel_use`).
    """

    albedo: np.ndarray
    patch_albedo: np.ndarray
    source: np.ndarray
    conventional: np.ndarray
    iterations: int = 0
    entries: int = 0
    info: dict = field(default_factory=dict)
    completed: np.ndarray | None = None


def estimate_diffuse(geom: SessionGeometry, cls: Classification, textures: np.ndarray,
                     F: sp.csr_matrix | None, method: str = DEFAULT_METHOD, *, combine: str = "brightest",
                     neighbours: str = "nearest", sharp: bool = True, tol: float = 1e-4, max_iter: int = 30,
                     reuse: dict | None = None, shift_samples: int = DEFAULT_SAMPLES, observed: Observed | None = None
                     ) -> Generator[Progress, None, DiffuseResult]:
    """Job (yields Progress("diffuse", done, total)): per-pixel diffuse albedo.

    geom, cls : session geometry; classification of the k textures.
    textures : (k, H, W, 3) float pixel values, in the order of ``cls.lights``.
    F : (P, P) csr form factors (not needed for ``conventional``).
    method : ``refined`` (default), ``radiosity`` (the paper's eq. 6 with eq. 7 conversions) or ``conventional``.
    combine : ``brightest``, ``least-specular`` or ``median`` (see the module docstring).
    neighbours : ``nearest``: each B_j from the texture whose light, when j was
        observed, was nearest p_i (eq. 7 converts least); ``same``: patch i's own.
    sharp : eq. 6 per corner pixel with its own B and H and the patch's gathered
        irradiance, averaged over the patches sharing the pixel; False: the paper's R_i.
    tol, max_iter : the refinement stops when no albedo changes by more than ``tol``.
    reuse : a dict kept between calls on the same ``geom``, ``cls`` and ``F``:
        per-light geometry, patch rows, eq. 7 factors, shadow rays and the shift are reused.
    shift_samples : ``refined``: head angles at which the neighbours' gathered irradiance is
        solved to move it to p_i (:mod:`core.estimation.shift`); 0 keeps it as observed.
    observed : :func:`core.estimation.observations.observe` of these textures, if made already.
    """
    _check_choices(method, combine)
    k = textures.shape[0]
    memo = _memo(reuse, cls, F, method, combine, neighbours)
    seen = observed or observe(geom, cls, textures, combine, memo.get("lg"), patches=method != "conventional")
    memo["lg"] = lg = seen.lg
    conv, unseen, obs = seen.conv, seen.unseen, seen.patches
    yield Progress("diffuse", 0, k + 1)
    if method == "conventional":
        yield Progress("diffuse", k + 1, k + 1)
        return replace(_conventional_result(geom, conv), info={"unseen_shadows": unseen})
    if F is None or obs is None:
        raise InvalidInput(f"method {method!r} needs the form factors")
    b_obs, h_obs, usable, score, trusted = obs
    terms, est, gath, entries = yield from _terms_and_completion(geom, F, cls, obs, memo, neighbours, combine)
    score_p = np.where(usable, score, -np.inf)
    patch = combine_over_lights(est, score_p, combine)
    iterations = 0
    fallback = geom.to_patches(conv)
    extra, comp = cpl.completion_terms(geom, cls.lights, obs, terms, memo)
    if method == "refined":
        solve = partial(refine, terms, est, gath, score_p, combine, fallback=fallback, b_obs=b_obs, h_obs=h_obs,
                        trusted=trusted, tol=tol, max_iter=max_iter, extra=extra)
        patch, iterations = yield from _refined(geom, F, cls, terms, solve, patch, fallback, trusted, memo,
                                                shift_samples)
    elif extra is not None:
        patch = _paper_with_completion(terms, est, gath, score_p, combine, patch, fallback, extra)
    albedo, patch = _sharp(geom, textures, lg, gath, score_p, combine) if sharp else (geom.to_pixels(patch), patch)
    src = _fill_from_conventional(albedo, conv)
    completed, info = _relied(geom, terms, gath, extra, fill_rho(patch, fallback), comp, obs)
    info["unseen_shadows"] = unseen
    yield Progress("diffuse", k + 1, k + 1)
    return DiffuseResult(albedo, patch, src, conv, iterations, entries, info, completed)


def _check_choices(method: str, combine: str) -> None:
    if method not in METHODS:
        raise InvalidInput(f"unknown method {method!r}: use one of {', '.join(METHODS)}")
    if combine not in COMBINES:
        raise InvalidInput(f"unknown combine {combine!r}: use one of {', '.join(COMBINES)}")


def _conventional_result(geom: SessionGeometry, conv: np.ndarray) -> DiffuseResult:
    """The ``conventional`` method's result: the per-pixel estimate (H, W, 3) without interreflections."""
    src = np.where(np.isfinite(conv).all(-1), SRC_CONVENTIONAL, SRC_NONE).astype(np.uint8)
    return DiffuseResult(conv, geom.to_patches(conv), src, conv)


def _fill_from_conventional(albedo: np.ndarray, conv: np.ndarray) -> np.ndarray:
    """Fill ``albedo`` (H, W, 3) in place from ``conv`` where it has no estimate; the (H, W) uint8 source codes."""
    src = np.where(np.isfinite(albedo).all(-1), SRC_PATCH, SRC_NONE).astype(np.uint8)
    fill = (src == SRC_NONE) & np.isfinite(conv).all(-1)
    albedo[fill] = conv[fill]
    src[fill] = SRC_CONVENTIONAL
    return src


def _relied(geom: SessionGeometry, terms: list[LightTerms], gath: np.ndarray, extra, rho: np.ndarray,
            comp: cpl.Completion | None, obs: tuple) -> tuple[np.ndarray | None, dict]:
    """(H, W) bool pixels whose patch took more than RELIED_SHARE of H + G from completed geometry, and counts.

    Completed geometry: the back sides (``extra``) and the boundary strips, whose part of a
    neighbour's radiosity is their share of its area (``geom.strip_share``).  None without either.
    """
    b_obs, h_obs, _, _, trusted = obs
    strip = geom.strip_share
    if extra is None and not strip.any():
        return None, {}
    share = np.zeros(geom.n_patches)
    for t in terms:                # every channel's share (a red patch's green gathers next to nothing)
        den = t.h_self[:, None] + gath[t.light_index, t.rows]
        part = np.zeros((t.rows.shape[0], 3))
        if extra is not None:
            part += extra(t, rho)
        if strip.any():
            f = t.f_sub
            fs = sp.csr_matrix((f.data * strip[f.indices], f.indices, f.indptr), shape=f.shape)
            part += refined_gather(replace(t, f_sub=fs), rho, b_obs, h_obs, trusted)
        with np.errstate(invalid="ignore", divide="ignore"):
            share[t.rows] = np.maximum(share[t.rows], (part / den).max(axis=1))
    rel = cpl.relied(share)
    completed = (geom.to_pixels(rel.astype(np.float64)) > 0) & geom.valid
    return completed, {"completed_sides": comp.n_sides if comp is not None else 0,
                       "completed_patches": int(rel.sum()), "strip_patches": int(np.count_nonzero(strip))}


#: sweeps of the paper's estimate with the completed sides' albedo updated from it
COMPLETION_SWEEPS = 3


def _paper_with_completion(terms: list[LightTerms], est: np.ndarray, gath: np.ndarray, score_p: np.ndarray,
                           combine: str, patch: np.ndarray, fallback: np.ndarray, extra) -> np.ndarray:
    """Eq. 6 with the completed sides' radiosity added, their albedo updated from the estimate (sweeps).

    Only the patches that see a completed side change; only they are recombined.
    """
    base = gath.copy()
    patch = patch.copy()
    touched = np.zeros(patch.shape[0], bool)
    for _ in range(COMPLETION_SWEEPS):
        rho = fill_rho(patch, fallback)
        for t in terms:
            i = t.light_index
            x = extra(t, rho)
            gath[i, t.rows] = base[i, t.rows] + x
            est[i, t.rows] = albedo_ratio(t.b_self, t.h_self, gath[i, t.rows])
            touched[t.rows[np.any(x != 0, axis=1)]] = True
        idx = np.nonzero(touched)[0]
        patch[idx] = combine_over_lights(est[:, idx], score_p[:, idx], combine)
    return patch


def _terms_and_completion(geom: SessionGeometry, F: sp.csr_matrix, cls: Classification, obs: tuple, memo: dict,
                          neighbours: str, combine: str
                          ) -> Generator[Progress, None, tuple[list[LightTerms], np.ndarray, np.ndarray, int]]:
    """:func:`_per_light`, with ``memo["completion"]`` (:func:`core.estimation.completion.completion`)
    computed meanwhile in a second thread when not there yet (its rays need the rows only)."""
    rows_of = _rows_of(obs[2], obs[3], combine)
    with ThreadPoolExecutor(1) as pool:
        if "completion" not in memo:
            ask = [(cls.lights[i], r) for i, r in enumerate(rows_of) if r.size]
            memo["completion"] = pool.submit(cpl.completion, geom, F, ask)
        out = yield from _per_light(geom, F, cls, obs, memo, neighbours, rows_of)
        if isinstance(memo["completion"], Future):
            memo["completion"] = memo["completion"].result()
    return out


def _rows_of(usable: np.ndarray, score: np.ndarray, combine: str) -> list[np.ndarray]:
    """Per light (k,), the patches whose estimate refers to it: the best-scored usable one's (all usable ones
    for ``median``); ``usable``, ``score`` (k, P)."""
    if combine == "median":
        return [np.nonzero(u)[0] for u in usable]
    best = np.argmax(np.where(usable, score, -np.inf), axis=0)
    has = usable.any(0)
    return [np.nonzero(has & (best == i))[0] for i in range(usable.shape[0])]


def _per_light(geom: SessionGeometry, F: sp.csr_matrix, cls: Classification, obs: tuple, memo: dict,
               neighbours: str, rows_of: list[np.ndarray]
               ) -> Generator[Progress, None, tuple[list[LightTerms], np.ndarray, np.ndarray, int]]:
    """Eq. 6 for the patches ``rows_of`` each light: terms, estimates (k, P, 3), gathered (k, P, 3), entries."""
    b_obs, h_obs, usable, score, trusted = obs
    k = len(cls.lights)
    P = geom.n_patches
    positions = np.stack([geom.patch_light_positions(light) for light in cls.lights])   # (k, P, 3)
    terms: list[LightTerms] = []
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
                t = light_terms(geom, F, i, light, rows, b_obs, h_obs, trusted, positions, neighbours)
                memo[("terms", i)] = t
            entries += t.h_new.shape[0]
            gath[i, rows] = paper_gather(t, b_obs, h_obs)
            est[i, rows] = albedo_ratio(t.b_self, t.h_self, gath[i, rows])
            terms.append(t)
        yield Progress("diffuse", i + 1, k + 1)
    return terms, est, gath, entries


def _refined(geom: SessionGeometry, F, cls: Classification, terms: list[LightTerms], solve, patch: np.ndarray,
             fallback: np.ndarray, trusted: np.ndarray, memo: dict, samples: int
             ) -> Generator[Progress, None, tuple[np.ndarray, int]]:
    """``refined``'s (P, 3) albedo and iterations: ``solve(patch, shifts=...)`` (:func:`refine`) to a fixed
    point, then with the shift (:func:`core.estimation.shift.indirect_shift`) from its albedo, again.

    The shift is second order in the albedo: a later pass (the specular lobes removed) with the same
    rows of every light keeps it (in ``memo``) and solves with it at once.
    """
    if not samples:
        return solve(patch=patch)
    cached = memo.get(("shift", samples))
    iterations = 0
    if cached is not None and len(cached[0]) == len(terms) and all(
            np.array_equal(r, t.rows) for r, t in zip(cached[0], terms, strict=True)):
        shifts = cached[1]
    else:
        patch, iterations = solve(patch=patch)
        shifts = yield from indirect_shift(geom, F, list(cls.lights), terms, fill_rho(patch, fallback), trusted,
                                           samples)
        memo[("shift", samples)] = ([t.rows for t in terms], shifts)
    patch, more = solve(patch=patch, shifts=shifts)
    return patch, iterations + more


def _memo(reuse: dict | None, cls: Classification, F, *settings) -> dict:
    """The part of ``reuse`` that belongs to this classification, form factors and settings (emptied otherwise)."""
    if reuse is None:
        return {}
    refs = reuse.get("refs")
    if refs is None or refs[0] is not cls or refs[1] is not F or refs[2] != settings:
        reuse.clear()
        reuse["refs"] = (cls, F, settings)
    return reuse


def _sharp(geom: SessionGeometry, textures: np.ndarray, lg: list[LightGeometry], gath: np.ndarray,
           score_p: np.ndarray, combine: str) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 6 per (patch, corner): ``pi v_x / (h_x + G_i s_ix)``, combined over lights, averaged per pixel
    (``s``: :attr:`SessionGeometry.corner_gather_scale`, G at the corner).

    Returns
    -------
    albedo : (H, W, 3); patch : (P, 3), the mean of each patch's corner values.
    """
    k, P = gath.shape[:2]
    pp = geom.patch_pixels.ravel()                                  # (P*4,)
    cs = geom.corner_gather_scale.ravel()[:, None]                  # (P*4, 1)
    if combine != "median":
        corner = _one_light_corners(pp, textures, lg, gath, cs)
    else:
        vals = np.full((k, P * 4, 3), np.nan)
        for i in range(k):
            g = np.repeat(gath[i], 4, axis=0) * cs                  # (P*4, 3)
            ok = np.isfinite(g).all(-1)
            vals[i, ok] = _corner_ratio(textures[i], lg[i], pp[ok], g[ok])
        corner = combine_over_lights(vals, np.repeat(score_p, 4, axis=1), combine)  # (P*4, 3)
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


def _corner_ratio(texture: np.ndarray, lg: LightGeometry, px: np.ndarray, g: np.ndarray) -> np.ndarray:
    """(n, 3) ``pi v / (h + G)`` of pixels ``px`` (n,) under one light with gathered irradiance ``g`` (n, 3)."""
    den = lg.h.ravel()[px, None] + g
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, np.pi * take_rows(texture.reshape(-1, 3), px) / den, np.nan)


def _one_light_corners(pp: np.ndarray, textures: np.ndarray, lg: list[LightGeometry],
                       gath: np.ndarray, cs: np.ndarray) -> np.ndarray:
    """(P*4, 3) corner values when each patch has its one light (``brightest``, ``least-specular``).

    The patches with a gathered irradiance under light i are those referred to it, one light per
    patch: what combining over lights would pick, without the (k, P*4, 3) array.
    """
    corner = np.full((pp.shape[0], 3), np.nan)
    for i in range(gath.shape[0]):
        rows = np.nonzero(np.isfinite(gath[i]).all(-1))[0]
        if rows.size == 0:
            continue
        idx = (rows[:, None] * 4 + np.arange(4)).ravel()
        v = _corner_ratio(textures[i], lg[i], pp[idx], np.repeat(gath[i, rows], 4, axis=0) * cs[idx])
        corner[idx] = np.where(np.isfinite(v).all(-1, keepdims=True), v, np.nan)
    return corner
