"""Every embree call of the product, behind a few batched calls on (n, 3) arrays (mm).

The scene is recentred on its bounding box (float32 keeps sub-micron precision far from the
origin); large batches are split across threads (embree releases the GIL).  Coincident opposite
surfaces (a sheet scanned from both sides) are resolved in every query: embree holds each vertex
moved :data:`SIDE_OFFSET_MM` along its vertex normal, so a ray takes the side that faces it;
hit distances and points are the unmoved mesh's.  The offset is far below every ray offset of the
product (1e-3 mm and up), so a ray leaving a surface never meets its own side.  A curved sheet's two
scans meet it at different points and their triangulations differ by up to their sagitta, far more
than the offset: rays given their origin's ``normals`` pass through the opposite side within
``coincident_mm`` of the origin (:meth:`RayScene.resolve`).
docs/estimation.md, "Sheets, open meshes and unseen surfaces".
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from core.parallel import thread_count

#: batches below this size run on the calling thread
_PARALLEL_MIN = 65536

#: embree's copy of the mesh stands this far (mm) in front of each side (see the module doc)
SIDE_OFFSET_MM = 2e-4
#: a surface facing against a ray's origin surface is its other side when their normals are
#: within this angle of opposite (a curved sheet's two triangulations tilt apart by edge / radius)
COINCIDENT_ANGLE_DEG = 30.0
_AGAINST = -np.cos(np.radians(COINCIDENT_ANGLE_DEG))
#: passes through the other side of a sheet per ray (a grazing ray may cross its facets more than once)
COINCIDENT_PASSES = 4
#: a ray passing through resumes this far (mm) beyond the hit
_RESUME_MM = 1e-3
#: the primitive-only query casts again the rays this much (mm) beyond ``coincident_mm`` by the plane
_PLANE_SLACK_MM = 0.01


@dataclass
class Hits:
    """First hits of a batch of rays.

    Attributes
    ----------
    t : (n,) float64 mm, distance along the (unit) direction; inf on a miss.
    prim : (n,) int64 triangle index; -1 on a miss.
    u, v : (n,) float64 barycentric coordinates of the hit on its triangle
        (the point is ``(1-u-v) a + u b + v c``).
    """

    t: np.ndarray
    prim: np.ndarray
    u: np.ndarray
    v: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        """(n,) bool: rays that hit a triangle."""
        return self.prim >= 0


class RayScene:
    """A static triangle mesh ready for ray queries.

    Parameters
    ----------
    vertices : (V, 3) float, mm.
    faces : (F, 3) int, vertex indices; a triangle's front (right-hand rule) is the
        side it is seen from when coincident with an opposite one.
    side_offset_mm : how far embree's copy of each vertex moves along its vertex
        normal (0: the mesh as given, coincident opposite surfaces unresolved).
    coincident_mm : rays cast with their origins' ``normals`` pass through a surface facing
        against the origin's that lies within this far (mm) of the origin along its normal
        (the other side of a sheet); 0: never.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, *, side_offset_mm: float = SIDE_OFFSET_MM,
                 coincident_mm: float = 0.0):
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise ValueError("vertices must be (V, 3) and faces (F, 3)")
        if len(f) == 0:
            raise ValueError("a ray scene needs at least one triangle")
        self.vertices = v
        self.faces = f.astype(np.int64)
        lo, hi = v.min(0), v.max(0)
        self._centre = (lo + hi) / 2.0
        self.extent = float(np.max(hi - lo))
        self.coincident_mm = float(coincident_mm)
        self._face_n: np.ndarray | None = None
        moved = v - self._centre
        if side_offset_mm:
            moved = moved + float(side_offset_mm) * _vertex_normals(v, self.faces)
        self._scene = rtcore_scene.EmbreeScene()
        self._mesh = TriangleMesh(self._scene, np.ascontiguousarray(moved, dtype=np.float32),
                                  np.ascontiguousarray(f, dtype=np.int32))
        # commit the scene now, on this thread, before any parallel query
        self._scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32))

    @property
    def n_triangles(self) -> int:
        return int(self.faces.shape[0])

    @property
    def centre(self) -> np.ndarray:
        """(3,) float64 mm: the bounding box centre, the origin of embree's (float32) frame."""
        return self._centre

    def _prep(self, origins: np.ndarray, directions: np.ndarray,
              tmax) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        o = np.ascontiguousarray(np.asarray(origins, dtype=np.float64).reshape(-1, 3) - self._centre, dtype=np.float32)
        d = np.ascontiguousarray(np.asarray(directions).reshape(-1, 3), dtype=np.float32)
        if tmax is None:
            return o, d, None
        t = np.broadcast_to(np.asarray(tmax, dtype=np.float32), (o.shape[0],))
        return o, d, np.ascontiguousarray(t, dtype=np.float32)

    def _map(self, fn, n: int, *arrays):
        """Run ``fn`` on slices of ``arrays``, split over short-lived threads when large."""
        k = thread_count()
        if n < _PARALLEL_MIN or k == 1:
            return [fn(*arrays)]
        bounds = np.linspace(0, n, k + 1).astype(int)
        out: list = [None] * k

        def work(i: int) -> None:
            s, e = bounds[i], bounds[i + 1]
            out[i] = fn(*(a[s:e] if a is not None else None for a in arrays))

        threads = [threading.Thread(target=work, args=(i,), name=f"embree-{i}") for i in range(1, k)]
        for t in threads:
            t.start()
        try:
            work(0)
        finally:
            for t in threads:
                t.join()
        if any(o is None for o in out):
            raise RuntimeError("a ray-casting thread failed")
        return out

    def first_hit(self, origins: np.ndarray, directions: np.ndarray, tmax=None, *,
                  normals: np.ndarray | None = None) -> Hits:
        """First hit of each ray.

        Parameters
        ----------
        origins : (n, 3) mm.
        directions : (n, 3), unit length (so that ``t`` is in mm).
        tmax : optional scalar or (n,) mm, farthest distance considered.
        normals : optional (n, 3) unit normals of the surfaces the rays leave (see ``coincident_mm``).
        """
        o, d, t = self._prep(origins, directions, tmax)
        n = o.shape[0]
        if n == 0:
            e = np.zeros(0)
            return Hits(e, np.zeros(0, np.int64), e, e)
        prim, tfar, u, v = self.resolve(o, d, t, normals)
        miss = prim < 0
        u[miss] = 0.0
        v[miss] = 0.0
        hits = Hits(tfar, prim, u, v)
        # the distance to the unmoved mesh (embree's copy stands SIDE_OFFSET_MM off it)
        h = np.nonzero(~miss)[0]
        p = self.points(hits)[h]
        o64 = np.asarray(origins, dtype=np.float64).reshape(-1, 3)[h]
        tfar[h] = np.einsum("ij,ij->i", p - o64, np.asarray(directions, dtype=np.float64).reshape(-1, 3)[h])
        tfar[miss] = np.inf
        return hits

    def _intersect(self, o: np.ndarray, d: np.ndarray, t: np.ndarray | None) -> tuple:
        """Embree's first hits of centred float32 rays: prim (n,) int64 (-1 on a miss), tfar, u, v (n,) float64."""
        def run(o_, d_, t_):
            if t_ is None:
                return self._scene.run(o_, d_, output=1)
            return self._scene.run(o_, d_, dists=t_.copy(), output=1)

        parts = self._map(run, o.shape[0], o, d, t)
        prim = np.concatenate([p["primID"] for p in parts]).astype(np.int64)
        prim[prim < 0] = -1
        return prim, *(np.concatenate([p[k] for p in parts]).astype(np.float64) for k in ("tfar", "u", "v"))

    def _face_normals(self, prim: np.ndarray) -> np.ndarray:
        """(n, 3) float32 unit right-hand normals of the hit triangles (any row on a miss)."""
        if self._face_n is None:
            fn, _ = face_normals(self.vertices, self.faces)
            self._face_n = np.nan_to_num(fn).astype(np.float32)
        return self._face_n[np.maximum(prim, 0)]

    def _other_side(self, d: np.ndarray, n: np.ndarray, prim: np.ndarray, t: np.ndarray,
                    slack: float = 0.0) -> np.ndarray:
        """(n,) bool: hits (distance ``t`` along ``d``) on a surface facing against the origins' normals
        ``n``, within ``coincident_mm`` (plus ``slack``) of the origin along them: the other side of the sheet."""
        against = np.einsum("ij,ij->i", self._face_normals(prim), n) < _AGAINST
        return (prim >= 0) & against & (t * np.einsum("ij,ij->i", d, n) < self.coincident_mm + slack)

    def _plane_distance(self, o: np.ndarray, d: np.ndarray, prim: np.ndarray) -> np.ndarray:
        """(n,) float64 distance along ``d`` from centred origins ``o`` to the plane of each hit triangle
        (the unmoved mesh's; inf on a miss or a ray along the plane)."""
        m = self._face_normals(prim).astype(np.float64)
        v0 = self.vertices[self.faces[np.maximum(prim, 0), 0]] - self._centre
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.einsum("ij,ij->i", v0 - o, m) / np.einsum("ij,ij->i", d, m)
        return np.where((prim >= 0) & np.isfinite(t), t, np.inf)

    def _backs(self, d: np.ndarray, prim: np.ndarray) -> np.ndarray:
        """(n,) bool: hits on a triangle's back."""
        return (prim >= 0) & (np.einsum("ij,ij->i", self._face_normals(prim), d) > 0)

    def resolve(self, o: np.ndarray, d: np.ndarray, t: np.ndarray | None, normals: np.ndarray | None) -> tuple:
        """First hits of centred float32 rays (see :meth:`_intersect`) that take the side of a sheet facing them.

        With ``coincident_mm``: a ray leaving a surface of ``normals`` (n, 3) passes through a surface
        facing against it within ``coincident_mm`` of the origin along them (up to
        :data:`COINCIDENT_PASSES` times); a ray meeting a back takes a front facing against it that
        lies within ``coincident_mm`` behind it.
        """
        prim, tfar, u, v = self._intersect(o, d, t)
        if self.coincident_mm <= 0:
            return prim, tfar, u, v
        if normals is not None:
            n = np.ascontiguousarray(np.asarray(normals).reshape(-1, 3), dtype=np.float32)
            idx = np.nonzero(self._other_side(d, n, prim, tfar))[0]
            for _ in range(COINCIDENT_PASSES):
                if idx.size == 0:
                    break
                step, (p2, f2, u2, v2) = self._beyond(o, d, t, idx, tfar)
                prim[idx], u[idx], v[idx] = p2, u2, v2
                tfar[idx] = np.where(p2 >= 0, step + f2, np.inf if t is None else t[idx])
                idx = idx[self._other_side(d[idx], n[idx], p2, tfar[idx])]
        idx = np.nonzero(self._backs(d, prim))[0]
        if idx.size:
            step, (p2, f2, u2, v2) = self._beyond(o, d, t, idx, tfar)
            mb, m2 = self._face_normals(prim[idx]), self._face_normals(p2)
            take = ((p2 >= 0) & (np.einsum("ij,ij->i", m2, d[idx]) < 0)
                    & (np.einsum("ij,ij->i", m2, mb) < _AGAINST)
                    & ((f2 + _RESUME_MM) * np.einsum("ij,ij->i", d[idx], mb) < self.coincident_mm))
            sel = idx[take]
            prim[sel], u[sel], v[sel], tfar[sel] = p2[take], u2[take], v2[take], step[take] + f2[take]
        return prim, tfar, u, v

    def _beyond(self, o: np.ndarray, d: np.ndarray, t: np.ndarray | None, idx: np.ndarray,
                tfar: np.ndarray) -> tuple:
        """The rays ``idx`` cast again from just beyond their hits: (step (m,), :meth:`_intersect`'s answer)."""
        step = tfar[idx] + _RESUME_MM
        o2 = np.ascontiguousarray(o[idx] + (step[:, None] * d[idx]).astype(np.float32))
        t2 = None if t is None else np.maximum(t[idx] - step, 0.0).astype(np.float32)
        return step, self._intersect(o2, d[idx], t2)

    def first_prim(self, origins: np.ndarray, directions: np.ndarray, *, centred: bool = False,
                   normals: np.ndarray | Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
        """Triangle index of each ray's first hit, -1 on a miss (no distance or barycentrics).

        Embree's primitive-id query alone: cheaper than :meth:`first_hit`
        where only the triangle is needed (form factors).  ``centred``: the origins are
        already relative to :attr:`centre` (float32 rays passed to embree as they are).
        ``normals``: as :meth:`first_hit`'s, or a function of ray indices (m,) giving their (m, 3)
        normals, asked for the rays that hit only; those meeting a back, or a surface facing against
        them near the origin (by the distance to the hit triangle's plane), are cast again.

        Returns
        -------
        (n,) int64.
        """
        if centred:
            o = np.ascontiguousarray(origins, dtype=np.float32).reshape(-1, 3)
            d = np.ascontiguousarray(directions, dtype=np.float32).reshape(-1, 3)
        else:
            o, d, _ = self._prep(origins, directions, None)
        if o.shape[0] == 0:
            return np.zeros(0, np.int64)
        prim = np.concatenate(self._map(lambda o_, d_: self._scene.run(o_, d_), o.shape[0], o, d)).astype(np.int64)
        prim[prim < 0] = -1
        if normals is not None and self.coincident_mm > 0:
            hit = np.nonzero(prim >= 0)[0]          # a few per cent of the rays: the rest stay as they are
            n = (normals(hit) if callable(normals) else np.asarray(normals).reshape(-1, 3)[hit]).astype(np.float32)
            near = self._plane_distance(o[hit], d[hit], prim[hit])
            # the slack covers embree's copy standing SIDE_OFFSET_MM off the plane: resolve decides
            again = self._other_side(d[hit], n, prim[hit], near, _PLANE_SLACK_MM) | self._backs(d[hit], prim[hit])
            idx = hit[again]
            if idx.size:
                prim[idx] = self.resolve(o[idx], d[idx], None, n[again])[0]
        return prim

    def occluded(self, origins: np.ndarray, directions: np.ndarray, tmax, *, centred: bool = False,
                 normals: np.ndarray | None = None) -> np.ndarray:
        """Whether anything lies on each segment ``origin + t * direction``, ``0 < t < tmax``.

        ``centred``: float32 origins already relative to :attr:`centre`, float32 directions and
        distances, passed to embree as they are.  ``normals``: as :meth:`first_hit`'s (only the
        blocked segments are cast again, for their first hit).

        Returns
        -------
        (n,) bool.
        """
        t: np.ndarray | None
        if centred:
            o = np.ascontiguousarray(origins, dtype=np.float32).reshape(-1, 3)
            d = np.ascontiguousarray(directions, dtype=np.float32).reshape(-1, 3)
            t = np.ascontiguousarray(np.broadcast_to(np.asarray(tmax, np.float32), (o.shape[0],)))
        else:
            o, d, t = self._prep(origins, directions, tmax)
        n = o.shape[0]
        if n == 0:
            return np.zeros(0, bool)

        def run(o_, d_, t_):
            return self._scene.run(o_, d_, dists=t_.copy(), query="OCCLUDED")

        blocked = np.concatenate(self._map(run, n, o, d, t)) >= 0
        if normals is not None and self.coincident_mm > 0 and t is not None:    # t: always, once prepared
            idx = np.nonzero(blocked)[0]
            if idx.size:
                nrm = np.asarray(normals, dtype=np.float32).reshape(-1, 3)[idx]
                blocked[idx] = self.resolve(o[idx], d[idx], t[idx], nrm)[0] >= 0
        return blocked

    def points(self, hits: Hits) -> np.ndarray:
        """(n, 3) float64 mm: world position of each hit (NaN on a miss)."""
        out = np.full((hits.prim.shape[0], 3), np.nan)
        h = hits.hit
        tri = self.vertices[self.faces[hits.prim[h]]]
        w0 = 1.0 - hits.u[h] - hits.v[h]
        out[h] = w0[:, None] * tri[:, 0] + hits.u[h, None] * tri[:, 1] + hits.v[h, None] * tri[:, 2]
        return out


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) unit mean of the unit right-hand normals of each vertex's triangles.

    Zero where they cancel (a vertex shared by opposite triangles) or where a
    vertex has no non-degenerate triangle.
    """
    n, _ = face_normals(vertices, faces)
    n = np.nan_to_num(n)
    idx = faces.ravel()
    acc = np.stack([np.bincount(idx, weights=np.repeat(n[:, c], 3), minlength=vertices.shape[0])
                    for c in range(3)], axis=1)
    norm = np.linalg.norm(acc, axis=1, keepdims=True)
    return np.where(norm > 1e-6, acc / np.where(norm > 1e-6, norm, 1.0), 0.0)


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (right-hand rule) and areas of triangles.

    Returns
    -------
    normals : (F, 3) float64.
    areas : (F,) float64, mm^2.
    """
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces)
    a = np.take(v, f[:, 0], axis=0)     # rows by np.take and the cross product written out: np.cross's
    e1 = np.take(v, f[:, 1], axis=0) - a    # and fancy indexing's values, three times faster
    e2 = np.take(v, f[:, 2], axis=0) - a
    cross = np.empty_like(e1)
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        cross[:, i] = e1[:, j] * e2[:, k] - e1[:, k] * e2[:, j]
    norm = np.sqrt(cross[:, 0] * cross[:, 0] + cross[:, 1] * cross[:, 1] + cross[:, 2] * cross[:, 2])
    with np.errstate(invalid="ignore", divide="ignore"):
        n = cross / norm[:, None]
    return n, norm / 2.0


def cosine_hemisphere(normals: np.ndarray, u1: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """Cosine-weighted directions about given normals (Malley's method).

    Parameters
    ----------
    normals : (n, 3) unit.
    u1, u2 : (n,) uniform samples in [0, 1).

    Returns
    -------
    (n, 3) unit directions, density cos(theta) / pi.
    """
    n = np.asarray(normals, dtype=np.float64)
    r = np.sqrt(u1)
    phi = 2.0 * np.pi * u2
    x, y = r * np.cos(phi), r * np.sin(phi)
    z = np.sqrt(np.maximum(0.0, 1.0 - u1))
    # orthonormal basis (Duff et al. 2017)
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1.0 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=1)
    bt = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    return x[:, None] * t + y[:, None] * bt + z[:, None] * n
