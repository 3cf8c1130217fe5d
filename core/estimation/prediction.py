"""The diffuse and specular parts the estimated maps predict for each observation.

- :func:`specular_residuals`: ``S = value - diffuse`` for the observations the
  specular fit uses, the diffuse part being ``(I / d^2)(rho / pi) cos theta_i``
  plus ``(rho / pi) G``, G the irradiance gathered from the rest of the object
  under that texture's light (one radiosity solve with the estimated albedo).
- :func:`specular_prediction`: the Torrance-Sparrow lobe that Ks and sigma
  predict on the diffuse-only observations (the specular passes remove it).
"""

from __future__ import annotations

import numpy as np

from core.estimation import completion as cpl
from core.estimation.classify import Classification
from core.estimation.diffuse import DiffuseResult, light_geometry
from core.estimation.gather import entry_irradiance
from core.scene import SessionGeometry, radiosity


def specular_residuals(geom: SessionGeometry, cls: Classification, textures: np.ndarray, diff: DiffuseResult, F,
                       lgs: list | None = None, fit_mask: np.ndarray | None = None,
                       comp: cpl.Completion | None = None):
    """Specular residuals of every light for every surface pixel: S (k, n, 3), theta, d, cos_r, usable (k, n).

    ``fit_mask``: (k, H, W) observations to compute S for (default: P_spec).
    ``lgs``: the k lights' :class:`core.diffuse.LightGeometry` if already computed.
    ``comp``: the completed back sides the diffuse estimate used (None: none).
    The interreflected part G of pixel p under light l is gathered with the light where it
    was for p's column (:func:`column_gather`), from one radiosity solve with all lights
    with a fitted observation as right-hand sides, (P, k', 3).
    """
    idx = np.flatnonzero(geom.valid)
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
        px_used = np.zeros(geom.valid.size, bool)
        for c, i in enumerate(spec):
            px_used[:] = False
            px_used[idx[usable[i]]] = True
            rows = np.nonzero(px_used[geom.patch_pixels].any(axis=1))[0]
            g = np.full((geom.n_patches, 3), np.nan)
            g[rows] = column_gather(geom, F, cls.lights[i], rows, rho_patch, h_patch[:, c], g_own[:, c], comp)
            G[i] = np.nan_to_num(geom.to_pixels(g)).reshape(-1, 3)[idx]
    for i in range(k):
        d[i] = lgs[i].d.ravel()[idx]
        if not usable[i].any():
            continue
        pred = rho_px / np.pi * lgs[i].h.ravel()[idx, None]
        if i in G:
            pred = pred + rho_px / np.pi * G[i]
        S[i] = textures[i].reshape(-1, 3)[idx] - pred
    return S, theta, d, np.repeat(cos_r[None], k, axis=0), usable


def column_gather(geom: SessionGeometry, F, light: int, rows: np.ndarray, rho: np.ndarray, h_own: np.ndarray,
                  g_own: np.ndarray, comp: cpl.Completion | None = None) -> np.ndarray:
    """(R, 3) irradiance that patches ``rows`` gather under ``light`` at *their* column's position p_i.

    ``sum_j F_ij rho_j (H_j(p_i) + G_j)``: every neighbour's direct part from p_i (one shadow
    ray per entry, as the diffuse estimate's :func:`core.estimation.gather.entry_irradiance`), its
    interreflected part ``G_j`` (``g_own`` (P, 3)) as solved with each patch lit at its own column
    (``h_own`` (P,)); plus, with ``comp``, the completed back sides' radiosity under p_i
    (:func:`core.estimation.completion.side_radiosity_gather`).  ``rho`` (P, 3) filled albedo.
    """
    pos = geom.patch_light_positions(light)[rows]
    f_sub = F[rows]
    h_new = entry_irradiance(geom, f_sub, pos)
    j = f_sub.indices
    contrib = f_sub.data[:, None] * rho[j] * (h_new[:, None] + g_own[j])
    r = np.repeat(np.arange(rows.shape[0]), np.diff(f_sub.indptr))
    out = np.empty((rows.shape[0], 3))
    for c in range(3):
        out[:, c] = np.bincount(r, weights=contrib[:, c], minlength=rows.shape[0])
    if comp is not None:
        part = cpl.light_part(geom, comp, light, rows)
        b_own = rho * (h_own[:, None] + g_own)
        out += cpl.side_radiosity_gather(comp, part, rho, b_own, h_own, np.ones(rho.shape[0], bool))
    return out


def specular_prediction(geom: SessionGeometry, cls: Classification, ks: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """The specular part of every P_diff observation that Ks and sigma predict.

    Parameters
    ----------
    ks : (H, W, 3) Ks; sigma : (H, W) radians (NaN: no prediction, 0 is used).

    Returns
    -------
    (k, H, W, 3) float64 ``(I / d^2) Ks / cos(theta_r) exp(-theta^2 / (2 sigma^2))`` on the
    P_diff pixels of each texture, 0 elsewhere.
    """
    k = len(cls.lights)
    out = np.zeros((k,) + geom.shape + (3,))
    view = geom.rig.view_vectors(geom.points)
    cos_r = np.einsum("hwi,hwi->hw", geom.normals, view)
    good = np.isfinite(ks).all(-1) & np.isfinite(sigma) & (sigma > 0) & (cos_r > 0)
    for i, light in enumerate(cls.lights):
        m = cls.diffuse[i] & good
        if not m.any():
            continue
        _, d = geom.rig.light_vectors(geom.points, light)
        th = np.deg2rad(cls.theta_deg[i][m].astype(np.float64))
        lobe = (geom.rig.light_intensity / np.square(d[m]) / cos_r[m]
                * np.exp(-np.square(th) / (2.0 * np.square(sigma[m]))))
        out[i][m] = ks[m] * lobe[:, None]
    return out
