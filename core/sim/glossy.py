"""One glossy bounce for the simulator: light reflected specularly once, then diffusely.

The paper's radiosity treats interreflections as diffuse only; a glossy object also throws its
highlights onto its neighbours (the paper's Fig. 10).  This module adds the path light -> the
Torrance-Sparrow lobe at ``q`` -> diffuse at ``p`` -> camera: ``E_g(p)`` is pi times the mean,
over cosine-weighted rays from ``p``, of the lobe's radiance from ``q`` towards ``p``, with the
light at each column's exact position (the lobe is sharp), gathered at the mesh vertices the
pixels use and interpolated to the hit point.  docs/simulator.md, "Radiometry".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.scene import cosine_hemisphere, direct_radiance, stratified_unit_square

#: rays leave the surface this far (mm) along the normal
OFFSET_MM = 1e-2


@dataclass
class GlossyRays:
    """Front-face hits of the gather rays from the used vertices.

    Attributes
    ----------
    start : (V_u + 1,) int, hits of vertex i are ``start[i]:start[i+1]``.
    points : (n_hits, 3) mm, hit points q.
    normals : (n_hits, 3) unit shading normals at q (facing the ray's origin side).
    face_normals : (n_hits, 3) unit geometric normals at q.
    direction : (n_hits, 3) unit, from q back towards the vertex.
    ks : (n_hits, 3), sigma : (n_hits,) material at q.
    n_rays : rays cast per vertex.
    """

    start: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    face_normals: np.ndarray
    direction: np.ndarray
    ks: np.ndarray
    sigma: np.ndarray
    n_rays: int


def cast_glossy_rays(sim, vertices: np.ndarray, n_rays: int, rng: np.random.Generator) -> GlossyRays:
    """Cast ``n_rays`` cosine-weighted rays from each used vertex; keep the front-face hits."""
    obj = sim.obj
    org = obj.vertices[vertices]
    nrm = obj.vertex_normals[vertices]
    u1, u2 = stratified_unit_square(n_rays, len(vertices), rng)
    dirs = cosine_hemisphere(np.repeat(nrm, n_rays, axis=0), u1.ravel(), u2.ravel())
    origins = np.repeat(org + OFFSET_MM * nrm, n_rays, axis=0)
    hits = sim.scene.first_hit(origins, dirs)
    fn = sim.fnormals[np.maximum(hits.prim, 0)]
    ok = hits.hit & (np.einsum("ij,ij->i", fn, dirs) < 0)
    idx = np.nonzero(ok)[0]
    owner = idx // n_rays
    q = sim.scene.points(hits)[idx]
    prim = hits.prim[idx]
    qn = obj.shading_normals(prim, hits.u[idx], hits.v[idx], q)
    back = -dirs[idx]
    flip = np.einsum("ij,ij->i", qn, back) < 0
    qn[flip] *= -1
    _, ks, sigma = obj.material(q, prim)
    start = np.searchsorted(owner, np.arange(len(vertices) + 1))
    return GlossyRays(start, q, qn, fn[idx], back, ks, sigma, n_rays)


def glossy_irradiance(sim, rays: GlossyRays, vertices: np.ndarray, light: int) -> np.ndarray:
    """Irradiance (H, W, 3) at each pixel from the light's one glossy bounce.

    Parameters
    ----------
    sim : the :class:`core.sim.simulator.Simulator`.
    rays : from :func:`cast_glossy_rays` on ``vertices`` (sorted used-vertex indices).
    """
    rs = sim.range_scan
    h, w = rs.valid.shape
    m = rs.valid
    rows, cols = np.nonzero(m)
    corner = np.searchsorted(vertices, sim.obj.faces[rs.prim[m]])         # (n, 3) into vertices
    # the (vertex, column) pairs the pixels need
    keys = np.unique((corner * w + cols[:, None]).ravel())
    pv, pc = np.divmod(keys, w)
    counts = rays.start[pv + 1] - rays.start[pv]
    pair_of_hit = np.repeat(np.arange(len(keys)), counts)
    first = np.repeat(rays.start[pv] - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    hit = first + np.arange(len(pair_of_hit))
    e_pair = np.zeros((len(keys), 3))
    if len(hit):
        lpos = sim.rig.light_world(light)[pc[pair_of_hit]]
        q = rays.points[hit]
        to = lpos - q
        dist = np.linalg.norm(to, axis=1)
        ldir = to / dist[:, None]
        lum = direct_radiance(rays.normals[hit], rays.direction[hit], ldir, dist, np.zeros((len(hit), 3)),
                              rays.ks[hit], rays.sigma[hit], sim.rig.light_intensity)
        lit = np.nonzero((lum.sum(1) > 0) & (np.einsum("ij,ij->i", rays.face_normals[hit], ldir) > 0))[0]
        lum_lit = np.zeros_like(lum)
        occ = sim.scene.occluded(q[lit] + OFFSET_MM * rays.face_normals[hit][lit], ldir[lit], dist[lit] - OFFSET_MM)
        keep = lit[~occ]
        lum_lit[keep] = lum[keep]
        np.add.at(e_pair, pair_of_hit, lum_lit)
        e_pair *= np.pi / rays.n_rays
    # back to pixels: barycentric over the triangle's corners, at the pixel's own column
    wts = np.stack([1 - rs.u[m] - rs.v[m], rs.u[m], rs.v[m]], axis=1)
    out = np.zeros((h, w, 3))
    g = np.zeros((len(rows), 3))
    for k in range(3):
        at = np.searchsorted(keys, corner[:, k] * w + cols)
        g += wts[:, k, None] * e_pair[at]
    out[m] = g
    return out
