"""Form factors by cosine-weighted hemisphere ray casting (Malley's method).

The share of cosine-distributed rays leaving a point (or a patch) that first
hit triangle ``j`` estimates the form factor to ``j``.  Rays that leave the
object hit nothing: the dark room is not modelled.  Results are sparse.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from core.raycast import RayScene, cosine_hemisphere, face_normals

#: origins are lifted this far (mm) along their normal before casting
RAY_OFFSET_MM = 1e-3


def stratified_unit_square(n_rays: int, n_points: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Jittered stratified samples, a fresh random rotation of the strata per point.

    Returns
    -------
    u1, u2 : (n_points, n_rays) float64 in [0, 1).
    """
    k = int(np.floor(np.sqrt(n_rays)))
    m = k * k
    i, j = np.divmod(np.arange(m), k)
    u1 = (i[None, :] + rng.random((n_points, m))) / k
    u2 = (j[None, :] + rng.random((n_points, m))) / k
    if m < n_rays:  # top up with plain random samples
        u1 = np.concatenate([u1, rng.random((n_points, n_rays - m))], axis=1)
        u2 = np.concatenate([u2, rng.random((n_points, n_rays - m))], axis=1)
    # Cranley-Patterson rotation of u2 decorrelates neighbouring points
    u2 = (u2 + rng.random((n_points, 1))) % 1.0
    return u1, u2


def gather(scene: RayScene, origins: np.ndarray, normals: np.ndarray, n_rays: int,
           rng: np.random.Generator, *, front_only: bool = True, chunk: int = 4096) -> sp.csr_matrix:
    """Point-to-triangle form factors by cosine-weighted rays.

    Parameters
    ----------
    scene : the occluding and receiving geometry.
    origins : (n, 3) mm, points on the surface.
    normals : (n, 3) unit, the side the points look at.
    n_rays : rays per point (stratified when a square number).
    front_only : a ray that hits the back of a triangle counts for nothing
        (it looks into a closed part: no light there).

    Returns
    -------
    (n, F) csr float64: entry (i, j) is the share of point i's rays whose
    first hit is triangle j; a row sums to at most 1.
    """
    origins = np.asarray(origins, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    n = origins.shape[0]
    fn, _ = face_normals(scene.vertices, scene.faces)
    rows, cols = [], []
    for s in range(0, n, chunk):
        e = min(n, s + chunk)
        m = e - s
        u1, u2 = stratified_unit_square(n_rays, m, rng)
        nrm = np.repeat(normals[s:e], n_rays, axis=0)
        dirs = cosine_hemisphere(nrm, u1.ravel(), u2.ravel())
        org = np.repeat(origins[s:e] + RAY_OFFSET_MM * normals[s:e], n_rays, axis=0)
        hits = scene.first_hit(org, dirs)
        ok = hits.hit
        if front_only:
            ok &= np.einsum("ij,ij->i", fn[np.maximum(hits.prim, 0)], dirs) < 0
        idx = np.nonzero(ok)[0]
        rows.append(s + idx // n_rays)
        cols.append(hits.prim[idx])
    r = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    c = np.concatenate(cols) if cols else np.zeros(0, np.int64)
    mat = sp.csr_matrix((np.full(r.shape[0], 1.0 / n_rays), (r, c)), shape=(n, scene.n_triangles))
    mat.sum_duplicates()
    return mat
