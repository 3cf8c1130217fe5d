"""The diffuse and specular parts the estimated maps predict for each observation.

- :func:`specular_residuals`: ``S = value - diffuse`` for the observations the
  specular fit uses, the diffuse part being ``(I / d^2)(rho / pi) cos theta_i``
  plus ``(rho / pi) G``, G gathered under that texture's light where it was for the
  pixel's column, every neighbour lit from there (:func:`column_gather`), with the
  completed back sides the diffuse estimate used.
- :func:`specular_prediction`: the Torrance-Sparrow lobe that Ks and sigma
  predict on the diffuse-only observations (the specular passes remove it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from core.estimation import completion as cpl
from core.estimation.classify import Classification
from core.estimation.diffuse import DiffuseResult
from core.estimation.observations import light_geometry
from core.parallel import ordered_map
from core.scene import SessionGeometry, radiosity
from core.scene.strip_gather import gathered_to_pixels


def specular_residuals(geom: SessionGeometry, cls: Classification, textures: np.ndarray, diff: DiffuseResult, F,
                       lgs: list | None = None, fit_mask: np.ndarray | None = None,
                       comp: cpl.Completion | None = None, memo: dict | None = None, pixels: np.ndarray | None = None):
    """Specular residuals of every light for every surface pixel: S (k, n, 3), theta, d, cos_r, usable (k, n).

    ``pixels``: (n,) flat indices of the surface pixels to compute (default: all of ``geom.valid``).
    ``fit_mask``: (k, H, W) observations to compute S for (default: P_spec).
    ``lgs``: the k lights' :class:`core.diffuse.LightGeometry` if already computed.
    ``comp``: the completed back sides the diffuse estimate used (None: none); ``memo`` keeps
    the rays of :func:`column_gather` between passes.
    The interreflected part G of pixel p under light l is gathered with the light where it
    was for p's column (:func:`column_gather`), from one radiosity solve with all lights
    with a fitted observation as right-hand sides, (P, k', 3).
    """
    idx = np.flatnonzero(geom.valid) if pixels is None else np.asarray(pixels, np.intp)
    k = textures.shape[0]
    n = idx.shape[0]
    rho_px = np.nan_to_num(diff.albedo.reshape(-1, 3)[idx])
    rho_patch = np.clip(np.nan_to_num(diff.patch_albedo), 0.0, 1.0)
    view = geom.rig.view_vectors(geom.points).reshape(-1, 3)[idx]
    nrm = geom.normals.reshape(-1, 3)[idx]
    cos_r = np.einsum("ij,ij->i", nrm, view)
    S = np.zeros((k, n, 3))
    theta = np.deg2rad(cls.theta_deg.reshape(k, -1)[:, idx].astype(np.float64))
    d = np.empty((k, n))
    usable = (cls.specular if fit_mask is None else fit_mask).reshape(k, -1)[:, idx]
    if lgs is None:
        lgs = [light_geometry(geom, light, cls.shadowed[i]) for i, light in enumerate(cls.lights)]
    spec = [i for i in range(k) if usable[i].any()]
    G = {}
    if F is not None and spec:
        h_patch = geom.to_patches(np.stack([lgs[i].h for i in spec], axis=-1))       # (P, k')
        # float32 sweeps (memory-bound with 3 k' right-hand sides): far below the tolerance
        B = radiosity.solve(F, rho_patch, irradiance=np.repeat(h_patch[..., None], 3, axis=2), tol=1e-4,
                            dtype=np.float32)
        g_own = radiosity.gather_irradiance(F, B)                                     # (P, k', 3)
        g = np.zeros((geom.n_patches, len(spec), 3))   # every patch of a fitted pixel is a row

        def one(c: int) -> tuple[np.ndarray, np.ndarray]:
            i = spec[c]
            px_used = np.zeros(geom.valid.size, bool)
            px_used[idx[usable[i]]] = True
            rows = np.nonzero(px_used[geom.patch_pixels].any(axis=1))[0]
            return rows, column_gather(geom, F, cls.lights[i], rows, rho_patch, h_patch[:, c], g_own[:, c], comp,
                                       memo)

        for c, (rows, g_rows) in enumerate(ordered_map(one, range(len(spec)))):   # the lights two at a time
            g[rows, c] = g_rows
        g_px = np.nan_to_num(gathered_to_pixels(geom, g, idx), copy=False)           # (n, k', 3), a new array
        G = {i: g_px[:, c] for c, i in enumerate(spec)}
    for i in range(k):
        d[i] = lgs[i].d.ravel()[idx]
        if not usable[i].any():
            continue
        pred = rho_px / np.pi * lgs[i].h.ravel()[idx, None]
        if i in G:
            pred = pred + rho_px / np.pi * G[i]
        S[i] = textures[i].reshape(-1, 3)[idx] - pred
    return S, theta, d, np.repeat(cos_r[None], k, axis=0), usable


#: neighbours whose column's head angle is within this of the receiving patch's (degrees) keep
#: their own column's direct irradiance (the light moved by less): no shadow ray
SAME_LIGHT_DEG = 1.5


@dataclass
class _ColumnTerms:
    """Geometry of :func:`column_gather` for one light's rows (kept between passes)."""

    rows: np.ndarray
    f_sub: sp.csr_matrix      # (R, P) form factors of the rows
    far: np.ndarray           # (nnz,) bool: j's light position differs from p_i's
    h_far: np.ndarray         # (far,) H_j(p_i) with shadows
    part: Any                 # the completed sides' light part (None without completion)


def _column_terms(geom: SessionGeometry, F, light: int, rows: np.ndarray, comp) -> _ColumnTerms:
    pos = geom.patch_light_positions(light)
    f_sub = F[rows]
    r = np.repeat(np.arange(rows.shape[0]), np.diff(f_sub.indptr))
    j = f_sub.indices
    ang = np.asarray(geom.rig.column_angles_deg, np.float64)[geom.patch_pixels[:, 0] % geom.shape[1]]
    diff = np.abs((ang[rows][r] - ang[j] + 180.0) % 360.0 - 180.0)
    far = diff > SAME_LIGHT_DEG
    h_far = geom.irradiance(geom.patch_centroids[j[far]], geom.patch_normals[j[far]], pos[rows][r[far]],
                            shadows=True)
    # the sides lit as every patch that sees them has it: a row's G does not depend on the rows asked
    part = cpl.light_part(geom, comp, light, rows, np.arange(geom.n_patches)) if comp is not None else None
    return _ColumnTerms(rows, f_sub, far, h_far, part)


def column_gather(geom: SessionGeometry, F, light: int, rows: np.ndarray, rho: np.ndarray, h_own: np.ndarray,
                  g_own: np.ndarray, comp: cpl.Completion | None = None, memo: dict | None = None) -> np.ndarray:
    """(R, 3) irradiance that patches ``rows`` gather under ``light`` at *their* column's position p_i.

    ``sum_j F_ij rho_j (H_j(p_i) + G_j)``: every neighbour's direct part from p_i (one shadow
    ray per entry whose column's angle differs by more than :data:`SAME_LIGHT_DEG`, else
    ``h_own`` (P,), its own column's), its interreflected part ``G_j`` (``g_own`` (P, 3)) as
    solved with each patch lit at its own column; plus, with ``comp``, the completed back
    sides' radiosity under p_i (:func:`core.estimation.completion.side_radiosity_gather`).
    ``rho`` (P, 3) filled albedo; ``memo`` keeps the rays per light between calls.
    """
    key = ("column", int(light))
    t = None if memo is None else memo.get(key)
    if t is None or not np.array_equal(t.rows, rows):
        t = _column_terms(geom, F, light, rows, comp)
        if memo is not None:
            memo[key] = t
    h = h_own[t.f_sub.indices]
    h[t.far] = t.h_far
    f_h = sp.csr_matrix((t.f_sub.data * h, t.f_sub.indices, t.f_sub.indptr), shape=t.f_sub.shape)
    out = f_h @ rho + t.f_sub @ (rho * g_own)
    if comp is not None:
        b_own = rho * (h_own[:, None] + g_own)
        out += cpl.side_radiosity_gather(comp, t.part, rho, b_own, h_own, np.ones(rho.shape[0], bool))
    return out


def diffuse_lobe_terms(geom: SessionGeometry, cls: Classification, px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per unit Ks, the lobe factor ``I / d^2 / cos_r`` (k, n) of each light's diffuse-only (P_diff) observation
    of the flat pixel indices ``px`` (n,) (0 where it is not one, or ``cos_r <= 0``), and theta^2 (k, n), rad^2."""
    pts, col = geom.points.reshape(-1, 3)[px], px % geom.shape[1]      # the head turns with the column
    view = geom.rig.camera_world()[col] - pts
    cos_r = np.einsum("ni,ni->n", geom.normals.reshape(-1, 3)[px], view) / np.linalg.norm(view, axis=-1)
    d2 = np.square(geom.rig.lights_world()[list(cls.lights)][:, col] - pts[None]).sum(-1)
    m = cls.diffuse.reshape(len(cls.lights), -1)[:, px] & (cos_r > 0)[None]
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.where(m, geom.rig.light_intensity / d2 / cos_r[None], 0.0)
    th2 = np.square(np.deg2rad(cls.theta_deg.reshape(len(cls.lights), -1)[:, px].astype(np.float64)))
    return np.nan_to_num(g), np.nan_to_num(th2)


def specular_prediction(geom: SessionGeometry, cls: Classification, ks: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """The specular part of every P_diff observation that Ks and sigma predict.

    Parameters
    ----------
    ks : (H, W, 3) Ks; sigma : (H, W) radians (NaN: no prediction, 0 is used).

    Returns
    -------
    (k, H, W, 3) float64 ``(I / d^2) Ks / cos(theta_r) exp(-theta^2 / (2 sigma^2))`` on the
    P_diff pixels of each texture, 0 elsewhere (:func:`diffuse_lobe_terms`).
    """
    out = np.zeros((len(cls.lights), geom.shape[0] * geom.shape[1], 3))
    good = geom.valid & np.isfinite(ks).all(-1) & np.isfinite(sigma) & (sigma > 0)
    px = np.flatnonzero(good)
    if px.size:
        g, th2 = diffuse_lobe_terms(geom, cls, px)
        sig = sigma.ravel()[px]
        out[:, px] = ks.reshape(-1, 3)[px][None] * (g * np.exp(-th2 / (2.0 * np.square(sig))[None]))[..., None]
    return out.reshape((len(cls.lights),) + geom.shape + (3,))
