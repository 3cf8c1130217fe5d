"""Procedural triangle meshes for the sample objects.

Every generator returns ``(vertices (V, 3) float64 mm, faces (F, 3) int64,
normals (V, 3) float64 unit)`` with faces wound counter-clockwise seen from
outside, so that face normals point out of the solid.
"""

from __future__ import annotations

import numpy as np

Mesh = tuple[np.ndarray, np.ndarray, np.ndarray]


def grid_faces(n_rows: int, n_cols: int, *, wrap_cols: bool = False, offset: int = 0) -> np.ndarray:
    """Two triangles per cell of a (n_rows, n_cols) vertex grid, row-major vertex order."""
    cols = n_cols if wrap_cols else n_cols - 1
    r, c = np.meshgrid(np.arange(n_rows - 1), np.arange(cols), indexing="ij")
    a = r * n_cols + c
    b = r * n_cols + (c + 1) % n_cols
    d = (r + 1) * n_cols + c
    e = (r + 1) * n_cols + (c + 1) % n_cols
    f = np.concatenate([np.stack([a, d, b], -1).reshape(-1, 3), np.stack([b, d, e], -1).reshape(-1, 3)])
    return f + offset


def ellipsoid(centre, radii, edge_mm: float) -> Mesh:
    """Closed ellipsoid, latitude-longitude tessellation with pole caps."""
    centre = np.asarray(centre, float)
    radii = np.asarray(radii, float)
    r_max = float(radii.max())
    n_lat = max(8, int(np.ceil(np.pi * r_max / edge_mm)))
    n_lon = max(12, int(np.ceil(2 * np.pi * r_max / edge_mm)))
    theta = np.linspace(0, np.pi, n_lat + 1)[1:-1]
    phi = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    unit = np.stack([np.sin(t) * np.sin(p), np.cos(t), np.sin(t) * np.cos(p)], -1).reshape(-1, 3)
    unit = np.concatenate([unit, [[0, 1, 0], [0, -1, 0]]])
    v = centre + unit * radii
    n = unit / radii
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    rings = n_lat - 1
    f = [grid_faces(rings, n_lon, wrap_cols=True)]
    top, bottom = rings * n_lon, rings * n_lon + 1
    j = np.arange(n_lon)
    f.append(np.stack([np.full(n_lon, top), j, (j + 1) % n_lon], -1))
    last = (rings - 1) * n_lon
    f.append(np.stack([np.full(n_lon, bottom), last + (j + 1) % n_lon, last + j], -1))
    faces = np.concatenate(f)
    return v, _orient_out(v, faces, centre), n


def revolution(profile_y: np.ndarray, profile_r: np.ndarray, edge_mm: float, *, centre_xz=(0.0, 0.0)) -> Mesh:
    """Closed surface of revolution about a vertical axis, with flat caps.

    Parameters
    ----------
    profile_y : (m,) mm, heights of the control points, top first.
    profile_r : (m,) mm, radius at each control point (> 0).

    The profile is the natural cubic spline through the control points (a
    straight segment for two points); its normals are exact.
    """
    y = np.asarray(profile_y, float)
    r = np.asarray(profile_r, float)
    # a smooth profile through the control points (a cubic spline in chord length),
    # so that shading normals and the faceted geometry agree everywhere
    chord = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(y), np.diff(r)))])
    if len(y) > 2:
        from scipy.interpolate import CubicSpline
        sy, sr = CubicSpline(chord, y, bc_type="natural"), CubicSpline(chord, r, bc_type="natural")
    else:
        def sy(t, nu=0):
            return np.interp(t, chord, y) if nu == 0 else np.full_like(t, (y[1] - y[0]) / chord[1])

        def sr(t, nu=0):
            return np.interp(t, chord, r) if nu == 0 else np.full_like(t, (r[1] - r[0]) / chord[1])
    # resample by arc length of the smooth curve
    t = np.linspace(0.0, chord[-1], 4000)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(sy(t)), np.diff(sr(t))))])
    m = max(4, int(np.ceil(arc[-1] / edge_mm)) + 1)
    ti = np.interp(np.linspace(0, arc[-1], m), arc, t)
    yi, ri = sy(ti), sr(ti)
    if np.any(ri <= 0):
        raise ValueError("the profile's radius must stay positive")
    dy, dr = sy(ti, 1), sr(ti, 1)
    r_max = float(ri.max())
    n_lon = max(16, int(np.ceil(2 * np.pi * r_max / edge_mm)))
    phi = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    cx, cz = centre_xz
    P, Y = np.meshgrid(phi, yi, indexing="xy")
    R = np.broadcast_to(ri[:, None], P.shape)
    v = np.stack([cx + R * np.sin(P), Y, cz + R * np.cos(P)], -1).reshape(-1, 3)
    # outward normal: the profile's tangent (dr, dy) turned a quarter, (-dy, dr) (top-first profiles)
    nr, ny = -dy, dr
    ln = np.hypot(nr, ny)
    nr, ny = nr / ln, ny / ln
    n = np.stack([nr[:, None] * np.sin(P), np.broadcast_to(ny[:, None], P.shape), nr[:, None] * np.cos(P)],
                 -1).reshape(-1, 3)
    faces = [grid_faces(m, n_lon, wrap_cols=True)]
    verts = [v]
    norms = [n]
    for row, up in ((0, 1.0), (m - 1, -1.0)):
        c = len(np.concatenate(verts))
        verts.append(np.array([[cx, yi[row], cz]]))
        norms.append(np.array([[0.0, up, 0.0]]))
        j = np.arange(n_lon)
        faces.append(np.stack([np.full(n_lon, c), row * n_lon + j, row * n_lon + (j + 1) % n_lon], -1))
    v = np.concatenate(verts)
    f = np.concatenate(faces)
    n = np.concatenate(norms)
    return v, _orient_by_normals(v, f, n), n


def cylinder(centre_bottom, radius: float, height: float, edge_mm: float) -> Mesh:
    """Closed vertical cylinder with flat caps."""
    cb = np.asarray(centre_bottom, float)
    y = np.array([cb[1] + height, cb[1]])
    return revolution(y, np.array([radius, radius]), edge_mm, centre_xz=(cb[0], cb[2]))


def prism(polygon_xz: np.ndarray, y_top: float, y_bottom: float, edge_mm: float) -> Mesh:
    """Closed vertical prism over a simple polygon (counter-clockwise seen from +Y),
    each side a regular grid; normals are the flat side normals (vertices not shared
    across sides, so creases stay sharp).
    """
    poly = np.asarray(polygon_xz, float)
    # orient the polygon so that the side normals (d_z, -d_x) point outwards
    d = np.roll(poly, -1, axis=0) - poly
    mid = poly + d / 2 - poly.mean(0)
    if np.sum(d[:, 1] * mid[:, 0] - d[:, 0] * mid[:, 1]) < 0:
        poly = poly[::-1]
    verts, faces, norms = [], [], []
    n_y = max(2, int(np.ceil((y_top - y_bottom) / edge_mm)) + 1)
    ys = np.linspace(y_top, y_bottom, n_y)
    count = 0
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        n_s = max(2, int(np.ceil(np.linalg.norm(b - a) / edge_mm)) + 1)
        t = np.linspace(0, 1, n_s)
        xz = a + t[:, None] * (b - a)
        Y, T = np.meshgrid(ys, np.arange(n_s), indexing="ij")
        v = np.stack([xz[T, 0], Y, xz[T, 1]], -1).reshape(-1, 3)
        d = b - a
        out = np.array([d[1], 0.0, -d[0]]) / np.linalg.norm(d)  # right of a->b seen from +Y is outside for CCW
        f = grid_faces(n_y, n_s, offset=count)
        verts.append(v)
        norms.append(np.tile(out, (len(v), 1)))
        faces.append(_orient_by_normals(np.concatenate(verts), f, np.concatenate(norms)))
        count += len(v)
    # caps: the polygon itself, ear-clipped (a fan from the centroid would span the
    # opening of a concave outline such as the V-fold's chevron with a false floor)
    cap = ear_clip(poly)
    for y, up in ((y_top, 1.0), (y_bottom, -1.0)):
        ring = np.stack([poly[:, 0], np.full(len(poly), y), poly[:, 1]], -1)
        f = cap + count
        verts.append(ring)
        norms.append(np.tile([0.0, up, 0.0], (len(poly), 1)))
        allv = np.concatenate(verts)
        faces.append(_orient_by_normals(allv, f, np.concatenate(norms)))
        count += len(poly)
    return np.concatenate(verts), np.concatenate(faces), np.concatenate(norms)


def ear_clip(polygon: np.ndarray) -> np.ndarray:
    """Triangles (k - 2, 3) of vertex indices covering a simple polygon (k, 2), convex or not."""
    poly = np.asarray(polygon, float)
    idx = list(range(len(poly)))
    x, z = poly[:, 0], poly[:, 1]
    sign = 1.0 if np.sum(x * np.roll(z, -1) - np.roll(x, -1) * z) > 0 else -1.0

    def cross(a: int, b: int, c: int) -> float:
        return sign * ((x[b] - x[a]) * (z[c] - z[a]) - (z[b] - z[a]) * (x[c] - x[a]))

    tris = []
    while len(idx) > 3:
        for i in range(len(idx)):
            a, b, c = idx[i - 1], idx[i], idx[(i + 1) % len(idx)]
            if cross(a, b, c) <= 0:
                continue                     # reflex corner: no ear
            if any(cross(a, b, p) >= 0 and cross(b, c, p) >= 0 and cross(c, a, p) >= 0
                   for p in idx if p not in (a, b, c)):
                continue                     # another corner inside
            tris.append((a, b, c))
            del idx[i]
            break
        else:
            raise ValueError("polygon is not simple: no ear to clip")
    a, b, c = idx
    tris.append((a, b, c))
    return np.array(tris, dtype=np.int64)


def merge(*meshes: Mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Concatenate meshes; also returns (F,) int part index per face."""
    verts, faces, norms, parts = [], [], [], []
    off = 0
    for i, (v, f, n) in enumerate(meshes):
        verts.append(v)
        faces.append(f + off)
        norms.append(n)
        parts.append(np.full(len(f), i))
        off += len(v)
    return np.concatenate(verts), np.concatenate(faces), np.concatenate(norms), np.concatenate(parts)


def _orient_out(v: np.ndarray, f: np.ndarray, centre: np.ndarray) -> np.ndarray:
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", n, tri.mean(1) - centre) < 0
    f = f.copy()
    f[flip] = f[flip][:, [0, 2, 1]]
    return f


def _orient_by_normals(v: np.ndarray, f: np.ndarray, normals: np.ndarray) -> np.ndarray:
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ref = normals[f].sum(1)
    flip = np.einsum("ij,ij->i", n, ref) < 0
    f = f.copy()
    f[flip] = f[flip][:, [0, 2, 1]]
    return f
