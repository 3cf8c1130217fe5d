"""A physically based simulation of the cylindrical scanner, with ground truth (docs/simulator.md).

For each column the head is at its own angle: the camera casts its ray fan
towards the rotation axis (the range image), and the single light sits at its
own world position.  A pixel's value is the contract's Torrance-Sparrow direct
term (with cast shadows, by embree) plus diffusely interreflected light,
``value = direct + (rho / pi) * G``, where ``G`` comes from a radiosity solution
on the object's triangles (:mod:`core.scene.radiosity`), solved at
``angle_samples`` head angles and interpolated periodically to every column.
Sensor noise and quantization are deterministic for a seed.
"""

from __future__ import annotations

from collections.abc import Generator
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from core.progress import Progress
from core.scene import RayScene, direct_radiance, face_normals, formfactors, radiosity
from core.session import Rig
from core.sim import glossy
from core.sim.objects import SampleObject

#: shadow and gather rays start this far (mm) off the surface
OFFSET_MM = 1e-2
#: a camera ray that slipped through an edge of a closed object is cast again this far (mm) to either side
EDGE_SHIFT_MM = 1e-3


@dataclass
class SimOptions:
    """Simulation settings.

    Attributes
    ----------
    noise : std of additive Gaussian sensor noise, contract value units.
    quantize : bits of the sensor's A/D converter over [0, rig full scale]
        (values above full scale saturate); None for no quantization.
    range_noise : std of range noise along the camera ray, mm.
    seed : random seed; the same seed gives the same session.
    interreflection : include diffuse interreflections.
    radiosity_tol : relative error bound at which the radiosity iteration stops.
    triangle_rays, vertex_rays : form-factor rays per triangle / per vertex.
    angle_samples : head angles at which the radiosity is solved (None: W / 4 within [32, 64]).
    glossy_bounce : add one glossy bounce (:mod:`core.sim.glossy`): the light
        reflected specularly by one part of the object, then diffusely by another.
    glossy_rays : gather rays per vertex for the glossy bounce.
    """

    noise: float = 0.0
    quantize: int | None = None
    range_noise: float = 0.0
    seed: int = 0
    interreflection: bool = True
    radiosity_tol: float = 1e-3
    triangle_rays: int = 64
    vertex_rays: int = 256
    angle_samples: int | None = None
    glossy_bounce: bool = False
    glossy_rays: int = 256


def default_edge_mm(height: int, rig: Rig) -> float:
    """Mesh edge length (mm) matched to the vertical pixel pitch of the scan."""
    heights = rig.row_heights(max(height, 2))
    pitch = float(heights[0] - heights[1])
    return float(np.clip(1.5 * pitch, 1.5, 5.0))


@dataclass
class RangeScan:
    """What the camera rays hit.

    Attributes
    ----------
    points : (H, W, 3) float64 mm, exact surface points (NaN where nothing was hit).
    measured : (H, W, 3) float32 mm, the range image as written (with range noise).
    prim, u, v : (H, W) triangle index (-1 on a miss) and barycentric coordinates.
    normals : (H, W, 3) float64 unit shading normals facing the camera.
    face_normals : (H, W, 3) float64 unit geometric normals facing the camera.
    valid : (H, W) bool.
    """

    points: np.ndarray
    measured: np.ndarray
    prim: np.ndarray
    u: np.ndarray
    v: np.ndarray
    normals: np.ndarray
    face_normals: np.ndarray
    valid: np.ndarray


@dataclass
class Simulator:
    """The simulated rig looking at one object.

    Parameters
    ----------
    obj : the object (a sheet is replaced by :meth:`SampleObject.two_sided`).
    rig : the head, with ``width`` columns.
    height : rows of the cylindrical images.
    options : simulation settings.
    """

    obj: SampleObject
    rig: Rig
    height: int
    options: SimOptions = field(default_factory=SimOptions)

    def __post_init__(self):
        #: a closed solid (not a sheet rendered as both its sides): a camera ray never meets its back first
        self.closed = not self.obj.sheet
        if self.obj.sheet:  # zero thickness, seen from both sides: rendered as both its sides
            self.obj = self.obj.two_sided()
        self.scene = RayScene(self.obj.vertices, self.obj.faces)
        self.fnormals, self.areas = face_normals(self.obj.vertices, self.obj.faces)

    @property
    def width(self) -> int:
        return self.rig.width

    # --------------------------------------------------------------- range
    def row_heights(self) -> np.ndarray:
        """(H,) mm: height on the axis that each row's camera ray aims at (top first)."""
        return self.rig.row_heights(self.height)

    def camera_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Origins (H, W, 3) and unit directions (H, W, 3) of the camera's ray fans (:meth:`Rig.camera_rays`)."""
        o, d = self.rig.camera_rays(self.height)
        return o.copy(), d

    @cached_property
    def range_scan(self) -> RangeScan:
        o, d = self.camera_rays()
        h, w = self.height, self.width
        hits = self._camera_hits(o.reshape(-1, 3), d.reshape(-1, 3))
        pts = self.scene.points(hits).reshape(h, w, 3)
        valid = hits.hit.reshape(h, w)
        prim = hits.prim.reshape(h, w)
        n = np.full((h * w, 3), np.nan)
        fn = np.full((h * w, 3), np.nan)
        sel = hits.hit
        n[sel] = self.obj.shading_normals(hits.prim[sel], hits.u[sel], hits.v[sel], pts.reshape(-1, 3)[sel])
        fn[sel] = self.fnormals[hits.prim[sel]]
        dd = d.reshape(-1, 3)
        for a in (n, fn):  # face the camera (the side the camera sees)
            flip = np.einsum("ij,ij->i", a, dd) > 0
            a[flip] *= -1
        rng = np.random.default_rng([self.options.seed, 1_000_003])
        measured = pts.copy()
        if self.options.range_noise > 0:
            t = rng.normal(0.0, self.options.range_noise, (h, w))
            measured = measured + t[..., None] * d
        return RangeScan(pts, measured.astype(np.float32), prim, hits.u.reshape(h, w), hits.v.reshape(h, w),
                         n.reshape(h, w, 3), fn.reshape(h, w, 3), valid)

    def _camera_hits(self, o: np.ndarray, d: np.ndarray):
        """First hits of the camera rays (n, 3); on a closed object, a ray that met a back face first slipped
        through an edge exactly (a fold's apex seen along its plane of symmetry: embree's crack) and is cast
        again EDGE_SHIFT_MM to either side, keeping a hit on a front face."""
        hits = self.scene.first_hit(o, d)
        if not self.closed:         # a sheet's two sides are coincident copies: its back copy is its other side
            return hits
        for side in (1.0, -1.0):
            back = hits.hit & (np.einsum("ij,ij->i", self.fnormals[np.maximum(hits.prim, 0)], d) > 0)
            if not back.any():
                break
            across = np.cross(d[back], (0.0, 1.0, 0.0))
            across /= np.maximum(np.linalg.norm(across, axis=1, keepdims=True), 1e-12)
            again = self.scene.first_hit(o[back] + side * EDGE_SHIFT_MM * across, d[back])
            front = again.hit & (np.einsum("ij,ij->i", self.fnormals[np.maximum(again.prim, 0)], d[back]) < 0)
            idx = np.nonzero(back)[0][front]
            for name in ("t", "prim", "u", "v"):
                getattr(hits, name)[idx] = getattr(again, name)[front]
        return hits

    @cached_property
    def ground_truth(self) -> dict[str, np.ndarray]:
        """Per-pixel truth: ``albedo`` (H, W, 3), ``specular`` (H, W, 3), ``roughness`` (H, W),
        ``normals`` (H, W, 3); NaN where invalid."""
        rs = self.range_scan
        h, w = self.height, self.width
        alb = np.full((h, w, 3), np.nan)
        ks = np.full((h, w, 3), np.nan)
        sig = np.full((h, w), np.nan)
        m = rs.valid
        a, k, s = self.obj.material(rs.points[m], rs.prim[m])
        alb[m], ks[m], sig[m] = a, k, s
        return {"albedo": alb, "specular": ks, "roughness": sig, "normals": rs.normals}

    # ------------------------------------------------------ interreflection
    @cached_property
    def _triangle_material(self) -> np.ndarray:
        c = self.obj.vertices[self.obj.faces].mean(1)
        return self.obj.material(c, np.arange(len(self.obj.faces)))[0]

    @cached_property
    def _used_vertices(self) -> np.ndarray:
        rs = self.range_scan
        return np.unique(self.obj.faces[rs.prim[rs.valid]])

    def form_factors(self) -> Generator[Progress, None, tuple]:
        """Triangle-to-triangle and (used) vertex-to-triangle form factors (job)."""
        if "_ff" not in self.__dict__:
            rng = np.random.default_rng([self.options.seed, 7])
            yield Progress("form factors", 0, 2)
            cent = self.obj.vertices[self.obj.faces].mean(1)
            f_tt = formfactors.gather(self.scene, cent + OFFSET_MM * self.fnormals, self.fnormals,
                                      self.options.triangle_rays, rng)
            yield Progress("form factors", 1, 2)
            vi = self._used_vertices
            vn = self.obj.vertex_normals[vi]
            f_vt = formfactors.gather(self.scene, self.obj.vertices[vi] + OFFSET_MM * vn, vn,
                                      self.options.vertex_rays, rng)
            # only triangles that a used vertex or a receiving triangle sees matter
            recv = np.nonzero(np.diff(f_tt.indptr) > 0)[0]
            rel = np.union1d(np.union1d(recv, np.unique(f_tt[recv].indices)), np.unique(f_vt.indices))
            self.__dict__["_ff"] = (f_tt[rel][:, rel].tocsr(), f_vt[:, rel].tocsr(), rel)
            yield Progress("form factors", 2, 2)
        return self.__dict__["_ff"]

    @cached_property
    def _glossy_rays(self) -> glossy.GlossyRays:
        rng = np.random.default_rng([self.options.seed, 11])
        return glossy.cast_glossy_rays(self, self._used_vertices, self.options.glossy_rays, rng)

    def _angle_grid(self) -> np.ndarray:
        n = self.options.angle_samples or int(np.clip(self.width // 4, min(self.width, 32), 64))
        a0 = float(self.rig.column_angles_deg[0])
        return a0 + np.arange(n) * 360.0 / n

    def triangle_irradiance(self, light: int, angles_deg: np.ndarray, tris: np.ndarray | None = None) -> np.ndarray:
        """Direct irradiance at triangle centroids for the light at the given head angles.

        Parameters
        ----------
        tris : (T',) triangle indices (default: all).

        Returns
        -------
        (T', A) float64, contract units (I cos / d^2, 0 where shadowed or behind).
        """
        from core.session import rotation_y
        if tris is None:
            tris = np.arange(len(self.obj.faces))
        pos = rotation_y(np.deg2rad(angles_deg)) @ self.rig.lights_head[light]   # (A, 3)
        fn = self.fnormals[tris]
        cent = self.obj.vertices[self.obj.faces[tris]].mean(1) + OFFSET_MM * fn
        to = pos[None, :, :] - cent[:, None, :]
        dist = np.linalg.norm(to, axis=-1)
        ldir = to / dist[..., None]
        cos = np.einsum("tj,taj->ta", fn, ldir)
        e = np.where(cos > 0, self.rig.light_intensity * cos / dist ** 2, 0.0)
        lit = np.nonzero(e.ravel() > 0)[0]
        occ = self.scene.occluded(np.repeat(cent, len(angles_deg), 0)[lit], ldir.reshape(-1, 3)[lit],
                                  dist.ravel()[lit] - OFFSET_MM)
        flat = e.ravel()
        flat[lit[occ]] = 0.0
        return flat.reshape(e.shape)

    def indirect_irradiance(self, light: int) -> Generator[Progress, None, np.ndarray]:
        """Job: irradiance G arriving at each pixel by interreflection, light ``light``.

        Returns
        -------
        (H, W, 3) float64, contract units (0 where invalid).
        """
        f_tt, f_vt, rel = yield from self.form_factors()
        if len(rel) == 0:          # a convex object sees nothing of itself
            yield Progress(f"interreflection light {light:02d}", 1, 1)
            return np.zeros((self.height, self.width, 3))
        angles = self._angle_grid()
        e = self.triangle_irradiance(light, angles, rel)            # (T', A)
        rho = self._triangle_material[rel]                          # (T', 3)
        b = _solve_open(f_tt, rho, e, self.options.radiosity_tol)
        g_vert = (f_vt @ b.reshape(len(rel), -1)).reshape(-1, len(angles), 3)  # (Vused, A, 3)
        # interpolate angle samples to columns, periodically
        n_a = len(angles)
        pos = ((self.rig.column_angles_deg - angles[0]) % 360.0) / (360.0 / n_a)
        i0 = np.floor(pos).astype(int) % n_a
        i1 = (i0 + 1) % n_a
        t = pos - np.floor(pos)
        rs = self.range_scan
        out = np.zeros((self.height, self.width, 3))
        m = rs.valid
        rows, cols = np.nonzero(m)
        vidx = np.searchsorted(self._used_vertices, self.obj.faces[rs.prim[m]])   # (n, 3)
        wts = np.stack([1 - rs.u[m] - rs.v[m], rs.u[m], rs.v[m]], axis=1)
        a0, a1, tt = i0[cols], i1[cols], t[cols]
        g = np.zeros((len(rows), 3))
        for k in range(3):
            gk = (1 - tt)[:, None] * g_vert[vidx[:, k], a0] + tt[:, None] * g_vert[vidx[:, k], a1]
            g += wts[:, k, None] * gk
        out[m] = g
        yield Progress(f"interreflection light {light:02d}", 1, 1)
        return out

    # ------------------------------------------------------------ textures
    def direct(self, light: int) -> np.ndarray:
        """(H, W, 3) float64: the direct term of every pixel (0 in cast shadow)."""
        rs = self.range_scan
        gt = self.ground_truth
        m = rs.valid
        x = rs.points[m]
        cols = np.nonzero(m)[1]
        lpos = self.rig.light_world(light)[cols]
        cpos = self.rig.camera_world()[cols]
        to = lpos - x
        dist = np.linalg.norm(to, axis=1)
        ldir = to / dist[:, None]
        vdir = cpos - x
        vdir /= np.linalg.norm(vdir, axis=1, keepdims=True)
        fn = rs.face_normals[m]
        val = direct_radiance(rs.normals[m], vdir, ldir, dist, gt["albedo"][m], gt["specular"][m],
                              gt["roughness"][m], self.rig.light_intensity)
        cand = np.nonzero((np.einsum("ij,ij->i", fn, ldir) > 0) & (val.sum(1) > 0))[0]
        occ = self.scene.occluded(x[cand] + OFFSET_MM * fn[cand], ldir[cand], dist[cand] - OFFSET_MM)
        val[cand[occ]] = 0.0
        val[np.einsum("ij,ij->i", fn, ldir) <= 0] = 0.0   # the geometric face is turned away
        out = np.zeros((self.height, self.width, 3))
        out[m] = val
        return out

    def texture_job(self, light: int) -> Generator[Progress, None, np.ndarray]:
        """Job: the texture of light ``light`` as the camera records it.

        Returns
        -------
        (H, W, 3) float32, NaN where invalid.
        """
        self.rig.check_light(light)
        img = self.direct(light)
        if self.options.interreflection:
            g = yield from self.indirect_irradiance(light)
            if self.options.glossy_bounce:
                g = g + glossy.glossy_irradiance(self, self._glossy_rays, self._used_vertices, light)
            img += np.nan_to_num(self.ground_truth["albedo"]) / np.pi * g
        img = self._sensor(img, light)
        img[~self.range_scan.valid] = np.nan
        return img.astype(np.float32)

    def texture(self, light: int) -> np.ndarray:
        """The texture of ``light`` (runs :meth:`texture_job` to completion)."""
        from core.progress import run
        return run(self.texture_job(light))

    def range_image(self) -> np.ndarray:
        """(H, W, 3) float32 mm: the range image as the scanner delivers it."""
        out = self.range_scan.measured.copy()
        out[~self.range_scan.valid] = np.nan
        return out

    def _sensor(self, img: np.ndarray, light: int) -> np.ndarray:
        o = self.options
        if o.noise > 0:
            rng = np.random.default_rng([o.seed, 2, light])
            img = np.maximum(img + rng.normal(0.0, o.noise, img.shape), 0.0)
        if o.quantize:
            fs = self.rig.full_scale
            levels = 2 ** int(o.quantize) - 1
            img = np.round(np.clip(img, 0.0, fs) / fs * levels) / levels * fs
        return img


def _solve_open(f: sp.csr_matrix, rho: np.ndarray, e: np.ndarray, tol: float) -> np.ndarray:
    """Radiosity ``B = rho (E + F B)`` for (T, A) irradiance ``e`` and (T, 3) albedo.

    Triangles that receive nothing (empty rows: every ray escapes) keep
    ``B = rho E``; only the receivers are iterated (:func:`core.scene.radiosity.solve`,
    in float32: the simulator's many right-hand sides make the sweeps
    memory-bound), to an error bound below ``tol`` of the largest radiosity.

    Returns
    -------
    (T, A, 3) float64.
    """
    b = rho[:, None, :] * e[:, :, None]
    recv = np.nonzero(np.diff(f.indptr) > 0)[0]
    if len(recv) == 0:
        return b
    t, a = e.shape
    f_r = f[recv]
    b_send = b.copy()
    b_send[recv] = 0.0
    rho_r = rho[recv][:, None, :]
    emission = b[recv] + rho_r * (f_r @ b_send.reshape(t, -1)).reshape(len(recv), a, 3)
    b[recv] = radiosity.solve(f_r[:, recv], rho[recv], emission=emission, tol=tol, max_iter=500,
                              method="jacobi", dtype=np.float32)
    return b
