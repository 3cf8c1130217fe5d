"""The patch mesh of a cylindrical range image.

Vertices are the valid pixels' points; each quad of four valid neighbouring
pixels ``(h, k), (h, k+1), (h+1, k+1), (h+1, k)`` (columns wrapping around
360 degrees) is a patch, split along its shorter diagonal into two
triangles whose front faces look at the camera.  The arrays mapping quads to
pixel corners and triangles to quads let later steps (cast shadows, form
factors, estimation, relighting) share one mesh.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from functools import cached_property

import numpy as np

from core.progress import Progress
from core.scene.raycast import RayScene, face_normals

#: default limit on a quad's longest edge, in median quad edges
MAX_EDGE_FACTOR = 4.0
#: a long quad whose plane is further than this (degrees) from a corner's normal is a bridge
BRIDGE_ANGLE_DEG = 30.0


def bent_quads(p: np.ndarray, n: np.ndarray, max_angle_deg: float = BRIDGE_ANGLE_DEG) -> np.ndarray:
    """(m,) bool: quads (m, 4, 3) mm whose plane is more than ``max_angle_deg`` from a corner normal (m, 4, 3)."""
    return _bridges(p, n, max_angle_deg)


def _bridges(p: np.ndarray, n: np.ndarray, max_angle_deg: float, min_known: int = 4) -> np.ndarray:
    """(m,) bool: quads (m, 4, 3) mm whose plane is more than ``max_angle_deg`` from a corner normal (m, 4, 3).

    A corner without a normal (NaN) counts as disagreeing, unless at least ``min_known``
    corners have one: then only those are asked.
    """
    pn = np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1])
    norm = np.linalg.norm(pn, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        pn = pn / norm[:, None]
        cos = np.abs(np.einsum("mj,mkj->mk", pn, n))
    known = np.isfinite(n).all(axis=2)
    ok = np.isfinite(cos) & (cos >= np.cos(np.deg2rad(max_angle_deg)))
    ok |= ~known & (known.sum(axis=1) >= min_known)[:, None]
    return ~(ok.all(axis=1) & (norm > 0))


#: a quad whose corners are seen from opposite sides of its plane beyond this cosine joins two sides
SIDES_COS = 0.02


def _joins_sides(p: np.ndarray, cams: np.ndarray) -> np.ndarray:
    """(m,) bool: quads (m, 4, 3) mm whose corners' cameras (m, 4, 3) mm lie on opposite sides of its plane.

    A scanned point is seen from the front of its surface, so such a quad
    joins the two sides of a thin sheet (one corner scanned on each side):
    it is no surface.
    """
    pn = np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1])
    to = cams - p
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.einsum("mj,mkj->mk", pn, to) / (np.linalg.norm(pn, axis=1)[:, None] * np.linalg.norm(to, axis=2))
    return (np.nanmax(cos, axis=1) > SIDES_COS) & (np.nanmin(cos, axis=1) < -SIDES_COS)


#: the two scans of a curved sheet, triangulated at different points, lie apart by up to about
#: edge^2 / (4 radius) along the normal: rays pass through the other side this near, in median edges
COINCIDENT_EDGE_SHARE = 0.1
#: a boundary quad is extended across its open edge by this share of its size (half a sample spacing)
STRIP_SHARE = 0.5
#: ... by at most this many median edges
STRIP_CAP = 4.0
#: a neighbour ray's hit this many median edges beyond the quad's plane has passed the surface's end
FREE_DEPTH_EDGES = 1.0


class RangeMesh:
    """Quads and triangles of a range image.

    Parameters
    ----------
    points : (H, W, 3) float, mm, world frame; NaN where invalid.
    camera_world : (W, 3) float, mm; used to turn front faces to the camera.
    wrap : columns are periodic (the image spans 360 degrees).
    max_edge_factor : quads with an edge longer than this many times the
        median quad edge are dropped: they bridge a range discontinuity
        (a near surface in front of a far one), are no surface, and would
        cast false shadows.  None keeps every quad.
    max_edge_mm : an absolute limit instead (overrides ``max_edge_factor``).
    normals : optional (H, W, 3) unit normals estimated from the range
        neighbourhoods (NaN where unknown).  Then a long quad is dropped only
        when it is a bridge: its plane normal is more than
        ``bridge_angle_deg`` from one of its corners' normals.  A real surface
        seen obliquely is sampled coarsely (the spacing grows as
        1 / cos(incidence)) but its quads lie in its own tangent plane; a quad
        across a range discontinuity stands nearly edge-on to the camera,
        across both surfaces' normals.  A corner without a normal (seen so
        sparsely that its neighbours lie beyond the range-jump distance, as the
        last sample of a face seen edge-on) is not asked when two corners have
        one.
    bridge_angle_deg : see ``normals``.

    A quad whose corners were seen from opposite sides of its plane (the two
    sides of a thin sheet, joined at its rim) is always dropped.

    Attributes
    ----------
    shape : (H, W).
    vertex_of_pixel : (H, W) int64, vertex index of each pixel, -1 if invalid.
    pixel_of_vertex : (V,) int64, flat pixel index ``h * W + k`` of each vertex.
    vertices : (V, 3) float64, mm.
    quad_pixels : (Q, 4) int64 flat pixel indices of the corners, in the order
        (h, k), (h, k+1), (h+1, k+1), (h+1, k).
    quad_vertices : (Q, 4) int64 vertex indices of the same corners.
    faces : (2Q, 3) int64 vertex indices; front faces towards the camera.
    face_quad : (2Q,) int64 quad of each triangle (triangles 2q and 2q+1).
    """

    def __init__(self, points: np.ndarray, camera_world: np.ndarray, *, wrap: bool = True,
                 max_edge_factor: float | None = MAX_EDGE_FACTOR, max_edge_mm: float | None = None,
                 normals: np.ndarray | None = None, bridge_angle_deg: float = BRIDGE_ANGLE_DEG):
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 3 or pts.shape[2] != 3:
            raise ValueError(f"points must be (H, W, 3), got {pts.shape}")
        h, w = pts.shape[:2]
        self.shape = (h, w)
        valid = ~np.isnan(pts[..., 0])
        self.pixel_of_vertex = np.flatnonzero(valid)
        self.vertex_of_pixel = np.full(h * w, -1, np.int64)
        self.vertex_of_pixel[self.pixel_of_vertex] = np.arange(len(self.pixel_of_vertex))
        self.vertex_of_pixel = self.vertex_of_pixel.reshape(h, w)
        self.vertices = pts.reshape(-1, 3)[self.pixel_of_vertex]
        self.points, self.wrap = pts, wrap

        rows, cols = np.mgrid[0:h - 1, 0:w if wrap else w - 1]
        rows, cols = rows.ravel(), cols.ravel()
        nxt = (cols + 1) % w
        corners = np.stack([rows * w + cols, rows * w + nxt, (rows + 1) * w + nxt, (rows + 1) * w + cols], axis=1)
        keep = valid.ravel()[corners].all(axis=1)
        corners = corners[keep]
        flat = pts.reshape(-1, 3)
        if len(corners) and (max_edge_mm is not None or max_edge_factor is not None):
            p = flat[corners]
            edges = np.linalg.norm(p - np.roll(p, -1, axis=1), axis=2)
            if max_edge_mm is not None:
                limit = max_edge_mm
            elif max_edge_factor is not None:
                limit = max_edge_factor * float(np.median(edges))
            drop = edges.max(axis=1) > limit
            if normals is not None and np.any(drop):
                drop[drop] = _bridges(p[drop], np.asarray(normals, dtype=np.float64).reshape(-1, 3)[corners[drop]],
                                      bridge_angle_deg, min_known=2)
            corners = corners[~drop]
        if len(corners):
            cams = np.asarray(camera_world, dtype=np.float64)[corners % w]
            corners = corners[~_joins_sides(flat[corners], cams)]
        self.quad_pixels = corners.astype(np.int64)
        qv = self.vertex_of_pixel.ravel()[self.quad_pixels]
        self.quad_vertices = qv

        # split along the shorter diagonal: a-c or b-d
        p = flat[self.quad_pixels]
        ac = np.linalg.norm(p[:, 2] - p[:, 0], axis=1)
        bd = np.linalg.norm(p[:, 3] - p[:, 1], axis=1)
        use_ac = ac <= bd
        t1 = np.where(use_ac[:, None], qv[:, [0, 1, 2]], qv[:, [0, 1, 3]])
        t2 = np.where(use_ac[:, None], qv[:, [0, 2, 3]], qv[:, [1, 2, 3]])
        faces = np.stack([t1, t2], axis=1).reshape(-1, 3)
        # front faces towards the camera of the quad's first column
        n, _ = face_normals(self.vertices, faces)
        centroid = self.vertices[faces].mean(axis=1)
        cam_col = np.repeat(self.quad_pixels[:, 0] % w, 2)
        toward = np.einsum("ij,ij->i", n, np.asarray(camera_world, dtype=np.float64)[cam_col] - centroid)
        flip = toward < 0
        faces[flip] = faces[flip][:, ::-1]
        self.faces = faces
        self.face_quad = np.repeat(np.arange(len(self.quad_pixels)), 2)
        self._scene: RayScene | None = None

    def boundary_strips(self, normals: np.ndarray | None = None, share: float = STRIP_SHARE,
                        cap_edges: float = STRIP_CAP, rays: tuple[np.ndarray, np.ndarray] | None = None,
                        turns: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Completion of the open boundary: a strip beyond every quad edge that no other quad shares.

        The scanned surface goes on beyond its last sample by about half a sample
        spacing (on average, up to a sheet's free edge, the top and bottom rows, or a
        silhouette), which the mesh, ending at the samples, leaves out.  Each boundary
        edge a-b of quad q (its other corners d next to a, c next to b) gets the quad
        extended across it in its own plane by ``share`` of its size:
        ``a' = a + share (a - d)``, ``b' = b + share (b - c)``, each move capped at
        ``cap_edges`` median edges; front faces towards the camera like the quad's.
        With ``normals`` (H, W, 3) a quad more than ``BRIDGE_ANGLE_DEG`` from one of its
        corners' normals (across a crease or a board's rim) is not extended.
        With ``rays`` (origins (H, W, 3) mm, unit directions (H, W, 3)) a corner is
        bounded by free space instead (:func:`free_space_moves`).  ``turns(p_pix, o_pix,
        plane_normals) -> (m,) bool`` names the corners where the surface turns away from
        the quad's plane (a board's rim, :mod:`core.scene.boundary_light`): they stay, and an
        edge whose two corners stay gets no strip.

        Returns
        -------
        vertices (2E, 3) mm (a', b' of each edge), faces (2E, 3) int64 into
        ``concat(self.vertices, vertices)``, quad (2E,) int64 of each strip triangle.
        """
        q = self.quad_vertices
        if len(q) == 0:
            return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
        e = np.arange(4)
        a, b = q[:, e], q[:, (e + 1) % 4]
        key = (np.minimum(a, b) * np.int64(len(self.vertices)) + np.maximum(a, b)).ravel()   # one int per edge
        _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
        qi, ei = np.divmod(np.nonzero(cnt[inv.ravel()] == 1)[0], 4)
        if normals is not None:
            flat = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
            bent = _bridges(self.vertices[q[qi]], flat[self.quad_pixels[qi]], BRIDGE_ANGLE_DEG, min_known=2)
            qi, ei = qi[~bent], ei[~bent]
        va, vb = q[qi, ei], q[qi, (ei + 1) % 4]
        vd, vc = q[qi, (ei + 3) % 4], q[qi, (ei + 2) % 4]
        x = self.vertices
        cap = cap_edges * self.median_edge_mm
        ext_a = self._strip_corner(va, vd, qi, share, cap, rays)
        ext_b = self._strip_corner(vb, vc, qi, share, cap, rays)
        if turns is not None and len(qi):
            sa, sb = self._staying(turns, qi, va, vb, vd, vc)
            ext_a[sa], ext_b[sb] = x[va[sa]], x[vb[sb]]
            go = ~(sa & sb)
            qi, va, vb, ext_a, ext_b = qi[go], va[go], vb[go], ext_a[go], ext_b[go]
        ext = np.concatenate([ext_a, ext_b])
        m, nv = len(qi), len(x)
        ia, ib = nv + np.arange(m), nv + m + np.arange(m)
        faces = np.concatenate([np.stack([va, vb, ib], 1), np.stack([va, ib, ia], 1)])
        quad = np.concatenate([qi, qi])
        allv = np.concatenate([x, ext])
        fn, _ = face_normals(allv, faces)
        qn, _ = face_normals(x, self.faces[2 * quad])
        flip = np.einsum("ij,ij->i", np.nan_to_num(fn), np.nan_to_num(qn)) < 0
        faces[flip] = faces[flip][:, ::-1]
        return ext, faces, quad.astype(np.int64)

    def _staying(self, turns, qi: np.ndarray, va: np.ndarray, vb: np.ndarray, vd: np.ndarray,
                 vc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(m,) bool each: corners ``va``, ``vb`` of the boundary edges of quads ``qi`` that stay (``turns``)."""
        pn = np.nan_to_num(face_normals(self.vertices, self.faces[2 * qi])[0])      # towards the camera
        pix = self.pixel_of_vertex
        stay = turns(pix[np.concatenate([va, vb])], pix[np.concatenate([vd, vc])], np.concatenate([pn, pn]))
        return stay[:len(qi)], stay[len(qi):]

    def _strip_corner(self, p: np.ndarray, o: np.ndarray, qi: np.ndarray, share: float, cap: float,
                      rays: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
        """(m, 3) mm: boundary vertices ``p`` (m,) moved away from ``o`` (m,) in quads ``qi`` (m,)."""
        x = self.vertices
        step = share * (x[p] - x[o])
        if rays is not None:
            free = free_space_moves(self, p, o, qi, rays)
            ok = np.isfinite(free[:, 0])
            step[ok] = free[ok]
        n = np.linalg.norm(step, axis=1, keepdims=True)
        return x[p] + step * np.minimum(1.0, cap / np.maximum(n, 1e-12))

    @property
    def n_quads(self) -> int:
        return int(self.quad_pixels.shape[0])

    @property
    def n_triangles(self) -> int:
        return int(self.faces.shape[0])

    @cached_property
    def median_edge_mm(self) -> float:
        """Median quad edge length (mm): the sampling pitch of the scan."""
        if self.n_quads == 0:
            return 0.0
        p = self.vertices[self.quad_vertices]
        return float(np.median(np.linalg.norm(p - np.roll(p, -1, axis=1), axis=2)))

    @property
    def coincident_mm(self) -> float:
        """Rays leaving one side of a sheet pass through its other side this near (mm,
        :data:`COINCIDENT_EDGE_SHARE` of the median edge; :class:`core.scene.raycast.RayScene`)."""
        return COINCIDENT_EDGE_SHARE * self.median_edge_mm

    def quad_areas(self) -> np.ndarray:
        """(Q,) float64 mm^2: area of each quad (sum of its two triangles)."""
        _, a = face_normals(self.vertices, self.faces)
        return a.reshape(-1, 2).sum(axis=1)

    def scene(self) -> RayScene:
        """The mesh as a :class:`core.scene.raycast.RayScene` (built once, then cached).

        Raises
        ------
        ValueError when the range image holds no quad at all.
        """
        if self._scene is None:
            if self.n_triangles == 0:
                raise ValueError("the range image has no four valid neighbouring pixels: no mesh to ray-cast")
            self._scene = RayScene(self.vertices, self.faces, coincident_mm=self.coincident_mm)
        return self._scene

    def close(self) -> None:
        """Drop the ray scene (and any worker threads it holds); :meth:`scene` rebuilds it."""
        close = getattr(self._scene, "close", None)
        if close is not None:
            close()
        self._scene = None


def display_mesh_job(points: np.ndarray, camera_world: np.ndarray) -> Generator[Progress, None,
                                                                              tuple[np.ndarray, np.ndarray]]:
    """Job: the range mesh of ``points`` (no wrap) as a viewer draws it.

    Returns
    -------
    vertices : (V, 3) float64 mm.
    faces : VTK's flat face list ``3, a, b, c, 3, ...`` (int64), empty when there is no triangle.
    """
    yield Progress("range mesh", 0, 1)
    mesh = RangeMesh(points, camera_world, wrap=False)
    faces = np.hstack([np.full((mesh.n_triangles, 1), 3), mesh.faces]).ravel() if mesh.n_triangles \
        else np.empty(0, np.int64)
    yield Progress("range mesh", 1, 1)
    return mesh.vertices, faces


def free_space_moves(mesh: RangeMesh, p: np.ndarray, o: np.ndarray, qi: np.ndarray,
                     rays: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """(m, 3) mm: how far boundary vertices ``p`` (m,) may move, bounded by free space; NaN rows: no bound.

    The pixel beyond ``p`` (``p + (p - o)`` on the grid, ``o`` its quad's corner across
    the edge) saw nothing, or something farther than its ray's crossing ``c`` with quad
    ``qi``'s plane: the surface ends between ``p`` and ``c``, so the move is
    ``(c - p) / 2``.  Where that pixel is off the image, or saw the quad's own surface
    or an occluder in front of it, the row is NaN.  ``rays``: origins (H, W, 3) mm and
    unit directions (H, W, 3) of the pixels' camera rays.
    """
    h, w = mesh.shape
    pix_p, pix_o = mesh.pixel_of_vertex[p], mesh.pixel_of_vertex[o]
    hp, kp = np.divmod(pix_p, w)
    ho, ko = np.divmod(pix_o, w)
    dk = (kp - ko + 1) % w - 1                          # -1, 0 or 1 across the wrap
    hb, kb = hp + (hp - ho), kp + dk
    kb = kb % w if mesh.wrap else kb
    inside = (hb >= 0) & (hb < h) & (kb >= 0) & (kb < w)
    out = np.full((len(p), 3), np.nan)
    if not inside.any():
        return out
    hb, kb, sel = hb[inside], kb[inside], np.nonzero(inside)[0]
    org, u = rays[0][hb, kb], rays[1][hb, kb]
    c4 = mesh.vertices[mesh.quad_vertices[qi[sel]]]
    pn = np.cross(c4[:, 2] - c4[:, 0], c4[:, 3] - c4[:, 1])
    xp = mesh.vertices[p[sel]]
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.einsum("ij,ij->i", xp - org, pn) / np.einsum("ij,ij->i", u, pn)
    seen = mesh.points[hb, kb]
    depth = np.einsum("ij,ij->i", seen - org, u)
    free = np.isnan(depth) | (depth > t + FREE_DEPTH_EDGES * mesh.median_edge_mm)
    ok = free & np.isfinite(t) & (t > 0)
    cross = org + t[:, None] * u
    out[sel[ok]] = 0.5 * (cross[ok] - xp[ok])
    return out

