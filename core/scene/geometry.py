"""The geometry of a scan session, shared by reflectance estimation and relighting.

:class:`SessionGeometry` gathers, once, what depends only on the range scan and the rig: the
estimated normals (:mod:`core.scene.range_fit`, crease-aware), the range mesh
(:class:`core.scene.RangeMesh`) and its ray scene, the patches (each quad of four valid
neighbouring pixels, with area, centroid and plane normal), the patch form factors
(:func:`core.scene.patch_form_factors`, cached in the session's ``cache/``), conversions between
pixel (H, W, ...) and patch (P, ...) arrays, and the direct irradiance of a point light with cast
shadows.  Units: millimetres; a point light of strength ``I`` at distance ``d`` gives irradiance
``I cos(theta_i) / d^2``.  docs/method.md, "Diffuse albedo: radiosity"; docs/formfactors.md.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import time
from collections.abc import Generator
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from core.errors import InvalidInput
from core.indexing import take_rows
from core.progress import Progress, run
from core.scene import ffcache, strip_gather
from core.scene.boundary_light import turning_corners
from core.scene.formfactors import DEFAULT_RAYS_PER_PATCH, patch_form_factors_job
from core.scene.range_fit import RangeFit, fit_range
from core.scene.rangemesh import RangeMesh
from core.scene.raycast import RayScene
from core.session import Session, is_periodic

#: file of the form-factor cache, relative to the session folder
CACHE_FILE = "cache/formfactors.npz"
#: bump when the patch definition or the estimator changes, so old caches are ignored
CACHE_VERSION = 11
#: default seed of the form-factor rays (results are reproducible)
DEFAULT_SEED = 0


class SessionGeometry:
    """Normals, range mesh, patches and form factors of one session.

    Parameters
    ----------
    session : an opened session (its ``range.exr`` is read on first use).
    normal_window : odd window size of the quadratic normal fit (default 5).
    crease_aware : sharp normals at creases (``quadratic_normals(crease_aware=True)``):
        a pixel near a fold takes the best-fitting window on its own side.
    rays_per_patch : form-factor rays cast from each patch.
    seed : seed of the form-factor rays.
    use_cache : read and write ``cache/formfactors.npz`` in the session folder.

    Attributes (computed on first use, then kept)
    ---------------------------------------------
    points : (H, W, 3) float64 mm, world frame; NaN where invalid (noisy range: moved along the rays).
    valid : (H, W) bool, pixels with a surface point.
    wrap : bool, columns span 360 degrees (the mesh and windows wrap).
    normals : (H, W, 3) float64 unit, towards the camera; NaN where no normal.
    mesh : RangeMesh; ``mesh.quad_pixels`` (P, 4) are the patches' corner pixels.
    scene : RayScene of the mesh (cast shadows, form factors).
    patch_pixels : (P, 4) int64 flat pixel indices ``h * W + k`` of each patch's corners.
    patch_areas : (P,) float64 mm^2.
    patch_centroids : (P, 3) float64 mm, mean of the four corner points.
    patch_normals : (P, 3) float64 unit: the quad's own plane normal (cross product of its diagonals:
        exact on planar faces, the normal at the quad's centre to second order on curved ones), towards
        the camera; the mean of the corners' estimated normals where the quad is degenerate.
    incidence : (H*W, P) csr float64, 1 where a pixel is a corner of a patch.
    pixel_patch_count : (H, W) int, how many patches share each pixel.
    """

    def __init__(self, session: Session, *, normal_window: int = 5,
                 rays_per_patch: int = DEFAULT_RAYS_PER_PATCH, seed: int = DEFAULT_SEED,
                 use_cache: bool = True, crease_aware: bool = True):
        self.session = session
        self.rig = session.rig
        self.shape = (session.height, session.width)
        self.normal_window = int(normal_window)
        self.crease_aware = bool(crease_aware)
        self.rays_per_patch = int(rays_per_patch)
        self.seed = int(seed)
        self.use_cache = use_cache
        self._ff: sp.csr_matrix | None = None
        #: a note when a damaged cache file was found and rebuilt, else None
        self.cache_note: str | None = None
        #: (P, P) csr shares of rays whose first hit is the back of a patch (set with the form factors)
        self.back_form_factors: sp.csr_matrix | None = None
        #: (P,) the share of the rays leaving each quad itself (not its strips) that F counts (idem)
        self.own_gather: np.ndarray | None = None
        #: where the last form factors came from: "computed", "cache" or None
        self.form_factor_source: str | None = None
        #: rays cast and seconds spent (wall time) by the last form-factor computation
        self.form_factor_rays, self.form_factor_seconds = 0, 0.0
        self._patch_light: dict[int, np.ndarray] = {}

    @cached_property
    def range_fit(self) -> RangeFit:
        """The normals, and the points with the range noise smoothed along their rays (:mod:`core.scene.range_fit`)."""
        return fit_range(self.session.points, self.camera_world, self.normal_window, wrap=self.wrap,
                         crease_aware=self.crease_aware)

    @cached_property
    def points(self) -> np.ndarray:
        return self.range_fit.points

    @cached_property
    def valid(self) -> np.ndarray:
        return self.session.valid

    @cached_property
    def wrap(self) -> bool:
        return is_periodic(self.rig)

    @cached_property
    def camera_world(self) -> np.ndarray:
        """(W, 3) float64 mm, the camera in every column."""
        return self.rig.camera_world()

    @cached_property
    def normals(self) -> np.ndarray:
        return self.range_fit.normals

    @cached_property
    def mesh(self) -> RangeMesh:
        if not np.any(self.valid):
            raise InvalidInput(f"{self.session.root}: range image has no valid pixel")
        m = RangeMesh(self.points, self.camera_world, wrap=self.wrap, normals=self.normals)
        if m.n_quads == 0:
            raise InvalidInput(f"{self.session.root}: no four neighbouring valid range pixels, so no patch")
        return m

    @property
    def scene(self) -> RayScene:
        return self.mesh.scene()

    @cached_property
    def form_factor_scene(self) -> tuple[RayScene, np.ndarray]:
        """The ray scene of the form factors and each triangle's patch (F',).

        The range mesh completed along its open boundary
        (:meth:`RangeMesh.boundary_strips`, each strip part of its quad's patch):
        the surface beyond the last samples, up to a sheet's free edge, sends and
        receives light too.  Shadows and camera rays use :attr:`scene`.
        """
        ext, faces, quad = self.boundary_strips
        if len(faces) == 0:
            return self.scene, self.mesh.face_quad
        scene = RayScene(np.concatenate([self.mesh.vertices, ext]), np.concatenate([self.mesh.faces, faces]),
                         coincident_mm=self.mesh.coincident_mm)
        return scene, np.concatenate([self.mesh.face_quad, quad])

    @cached_property
    def boundary_strips(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`RangeMesh.boundary_strips`, bounded by free space, none where the captured light
        shows the surface turning at the boundary (:mod:`core.scene.boundary_light`)."""
        rays = self.rig.camera_rays(self.shape[0])
        lights = list(self.session.lights)

        def turns(p_pix: np.ndarray, o_pix: np.ndarray, plane_normals: np.ndarray) -> np.ndarray:
            textures = [self.session.texture(light) for light in lights]
            return turning_corners(self.points, p_pix, o_pix, plane_normals, textures, lights, self.rig)
        return self.mesh.boundary_strips(self.normals, rays=rays, turns=turns if lights else None)

    @cached_property
    def strip_share(self) -> np.ndarray:
        """(P,) float64: the share of each patch's area (its quad and its strips) that is boundary strip."""
        return strip_gather.strip_share(self.mesh.vertices, self.boundary_strips, self.patch_areas)

    @cached_property
    def corner_gather_scale(self) -> np.ndarray:
        """(P, 4) factor on each patch's G at each corner (:mod:`core.scene.strip_gather`); needs the form factors."""
        F = self.form_factors()
        return strip_gather.corner_scale(self.patch_pixels, self.valid.size, self.strip_share > 0,
                                         self.own_gather, np.asarray(F.sum(axis=1)).ravel())

    @property
    def n_patches(self) -> int:
        return self.mesh.n_quads

    @cached_property
    def patch_pixels(self) -> np.ndarray:
        return self.mesh.quad_pixels

    @cached_property
    def patch_areas(self) -> np.ndarray:
        return self.mesh.quad_areas()

    @cached_property
    def patch_centroids(self) -> np.ndarray:
        return self.points.reshape(-1, 3)[self.patch_pixels].mean(axis=1)

    @cached_property
    def patch_normals(self) -> np.ndarray:
        p = self.points.reshape(-1, 3)[self.patch_pixels]           # (P, 4, 3)
        geo = np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1])
        norm = np.linalg.norm(geo, axis=1)
        mean = np.nansum(self.normals.reshape(-1, 3)[self.patch_pixels], axis=1)
        bad = ~(norm > 1e-9 * np.square(self.mesh.median_edge_mm))
        geo[bad] = mean[bad]
        cam = self.camera_world[self.patch_pixels[:, 0] % self.shape[1]]
        geo *= np.where(np.einsum("ij,ij->i", geo, cam - self.patch_centroids) < 0, -1.0, 1.0)[:, None]
        return geo / np.linalg.norm(geo, axis=1, keepdims=True)

    @cached_property
    def incidence(self) -> sp.csr_matrix:
        p = self.n_patches
        h, w = self.shape
        rows = self.patch_pixels.ravel()
        cols = np.repeat(np.arange(p), 4)
        return sp.csr_matrix((np.ones(rows.shape[0]), (rows, cols)), shape=(h * w, p))

    @cached_property
    def pixel_patch_count(self) -> np.ndarray:
        return np.asarray(self.incidence.sum(axis=1)).reshape(self.shape).astype(np.int64)

    # ------------------------------------------------ pixels <-> patches
    def to_patches(self, image: np.ndarray) -> np.ndarray:
        """Mean of a pixel quantity over each patch's four corners.

        Parameters
        ----------
        image : (H, W, ...) per-pixel values (NaN propagates).

        Returns
        -------
        (P, ...) float64.
        """
        a = np.asarray(image, dtype=np.float64)
        flat = a.reshape((-1,) + a.shape[2:])
        c = [np.take(flat, self.patch_pixels[:, k], axis=0) for k in range(4)]
        return (c[0] + c[1] + c[2] + c[3]) / 4.0        # the corners' mean, in mean()'s order

    def to_pixels(self, values: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        """Mean over the patches sharing each pixel (docs/method.md: per-pixel albedo).

        Parameters
        ----------
        values : (P, ...) per-patch values; NaN entries are left out of the mean.
        weights : optional (P,) non-negative weights (0 leaves a patch out).

        Returns
        -------
        (H, W, ...) float64; NaN where no patch (with a finite value) shares the pixel.
        """
        v = np.asarray(values, dtype=np.float64)
        tail = v.shape[1:]
        v2 = v.reshape(v.shape[0], -1)
        ok = np.isfinite(v2)
        wt = np.ones(v.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64)
        if ok.all():   # every value finite: one weight column serves them all (the same sums, faster)
            num = self.incidence @ (v2 if weights is None else v2 * wt[:, None])
            den = (self.incidence @ wt)[:, None]
        else:
            num = self.incidence @ (np.where(ok, v2, 0.0) * wt[:, None])
            den = self.incidence @ (ok * wt[:, None])
        with np.errstate(invalid="ignore", divide="ignore"):
            out = num / np.where(den > 0, den, np.nan)
        return out.reshape(self.shape + tail)

    # ------------------------------------------------------- irradiance
    def light_positions(self, light: int) -> np.ndarray:
        """(W, 3) float64 mm: candidate ``light`` in every column (it moves with the head)."""
        return self.rig.light_world(light)

    def patch_light_positions(self, light: int) -> np.ndarray:
        """(P, 3) float64 mm, read-only (kept per light): the one light position each patch's quantities refer to.

        A patch spans two columns, taken with the light at two world
        positions; its reference position is their mean.
        """
        if light not in self._patch_light:
            cols = self.patch_pixels[:, :2] % self.shape[1]
            lw = self.light_positions(light)
            self._patch_light[light] = pos = 0.5 * (lw[cols[:, 0]] + lw[cols[:, 1]])
            pos.flags.writeable = False
        return self._patch_light[light]

    @cached_property
    def shadow_lift_mm(self) -> float:
        """Shadow rays start this far along the normal (half the median quad edge)."""
        return 0.5 * self.mesh.median_edge_mm

    def irradiance(self, points: np.ndarray, normals: np.ndarray, light_pos: np.ndarray,
                   *, shadows: bool = True) -> np.ndarray:
        """Direct irradiance ``I max(0, N.L) / d^2`` of point lights, 0 where shadowed.

        ``points`` (n, 3) mm with unit ``normals`` (n, 3), ``light_pos`` (n, 3) or (3,) mm the light each
        sees; ``shadows``: test the segment to the light against the range mesh.

        Returns
        -------
        (n,) float64, contract irradiance units.
        """
        x = np.asarray(points, dtype=np.float64)
        n = np.asarray(normals, dtype=np.float64)
        to = np.broadcast_to(np.asarray(light_pos, dtype=np.float64), x.shape) - x
        d = np.linalg.norm(to, axis=1)
        ldir = to / d[:, None]
        cos = np.einsum("ij,ij->i", n, ldir)
        e = np.where(cos > 0, self.rig.light_intensity * np.maximum(cos, 0.0) / np.square(d), 0.0)
        if shadows:
            lit = np.nonzero(e > 0)[0]
            if lit.size:
                origin = take_rows(x, lit) + self.shadow_lift_mm * take_rows(n, lit)
                seg = take_rows(to, lit) - self.shadow_lift_mm * take_rows(n, lit)
                dist = np.linalg.norm(seg, axis=1)
                blocked = self.scene.occluded(origin, seg / dist[:, None], dist)
                e[lit[blocked]] = 0.0
        return e

    def irradiance_from(self, points: np.ndarray, normals: np.ndarray, light_pos: np.ndarray) -> np.ndarray:
        """(n, A) float32 direct irradiance, shadows included, of points (n, 3) mm with unit normals
        (n, 3) from each of A light positions (A, 3) mm: :meth:`irradiance` for many lights at
        once, in float32 in the ray scene's own frame (one batch of shadow rays)."""
        c = self.scene.centre
        x = (np.asarray(points, np.float64) - c).astype(np.float32)
        n = np.asarray(normals, np.float32)
        lp = (np.asarray(light_pos, np.float64) - c).astype(np.float32)
        to = lp[None, :, :] - x[:, None, :]                                    # (n, A, 3)
        d2 = np.einsum("naj,naj->na", to, to)
        cos = np.einsum("nj,naj->na", n, to) / np.sqrt(d2)
        e = np.where(cos > 0, np.float32(self.rig.light_intensity) * cos / d2, np.float32(0.0))
        lit = np.nonzero(e.ravel() > 0)[0]
        if lit.size:
            pi, lift = lit // lp.shape[0], np.float32(self.shadow_lift_mm)
            origin = take_rows(x, pi) + lift * take_rows(n, pi)
            seg = take_rows(to.reshape(-1, 3), lit) - lift * take_rows(n, pi)
            dist = np.sqrt(np.einsum("ij,ij->i", seg, seg))
            blocked = self.scene.occluded(origin, seg / dist[:, None], dist, centred=True)
            e.reshape(-1)[lit[blocked]] = 0.0
        return e

    def patch_irradiance(self, light_pos: np.ndarray, *, shadows: bool = True) -> np.ndarray:
        """(P,) direct irradiance at each patch centroid from light position(s) (3,) or (P, 3) mm."""
        return self.irradiance(self.patch_centroids, self.patch_normals, light_pos, shadows=shadows)

    # ---------------------------------------------------- form factors
    def cache_key(self) -> str:
        """Hex digest of what the form factors depend on: range.exr bytes, rays, seed, normals window."""
        h = hashlib.sha256()
        h.update(self.session.path_of(self.session.manifest["range"]).read_bytes())
        h.update(np.ascontiguousarray(self.boundary_strips[0]).tobytes())   # they depend on the textures too
        h.update(f"v{CACHE_VERSION} rays={self.rays_per_patch} seed={self.seed} "
                 f"w={self.normal_window} crease={self.crease_aware} wrap={self.wrap}".encode())
        return h.hexdigest()

    def form_factors_job(self) -> Generator[Progress, None, sp.csr_matrix]:
        """Job: the (P, P) csr form factors F_ij, from the cache when it matches.

        Yields Progress("form factors", done, total).  Sets
        :attr:`form_factor_source` to ``"cache"`` or ``"computed"``.
        """
        if self._ff is not None:
            return self._ff
        path = self.session.root / CACHE_FILE
        key = self.cache_key() if self.use_cache else ""
        if self.use_cache and os.path.lexists(path):
            cached = ffcache.read(path, key, self.n_patches)
            if cached is None and path.is_file() and not ffcache.is_readable(path):
                self.cache_note = f"note: {path}: damaged cache file, rebuilt"
                logging.getLogger("reflectscan").warning(self.cache_note)
            if cached is not None:
                self._ff, self.back_form_factors, self.own_gather = cached
                self.form_factor_source = "cache"
                yield Progress("form factors", 1, 1)
                return self._ff
        start = time.perf_counter()
        scene, face_patch = self.form_factor_scene
        back: dict = {}
        F = yield from patch_form_factors_job(scene, face_patch, self.n_patches, self.rays_per_patch,
                                              np.random.default_rng(self.seed), patch_normals=self.patch_normals,
                                              back=back, own=np.arange(len(face_patch)) < len(self.mesh.faces))
        self.form_factor_rays = self.rays_per_patch * int(np.count_nonzero(self.patch_areas > 0))
        self.form_factor_seconds = time.perf_counter() - start
        self._ff, self.back_form_factors, self.own_gather = F, back["back"], back["own"]
        self.form_factor_source = "computed"
        if self.use_cache:
            with contextlib.suppress(OSError):  # a read-only session still estimates; it just does not cache
                ffcache.write(path, key, F, self.back_form_factors, self.own_gather)
        return F

    def form_factors(self) -> sp.csr_matrix:
        """The form factors (blocking; see :meth:`form_factors_job`)."""
        return run(self.form_factors_job())

    def close(self) -> None:
        """Release the ray scene."""
        if "mesh" in self.__dict__:
            self.mesh.close()


def session_geometry(session: Session, *, rays_per_patch: int = DEFAULT_RAYS_PER_PATCH,
                     seed: int = DEFAULT_SEED) -> SessionGeometry:
    """The estimation's own geometry of a session (normals, range mesh, cached form factors): relighting,
    residuals and export use it, so they shade with exactly the model the maps were estimated with."""
    return SessionGeometry(session, rays_per_patch=rays_per_patch, seed=seed)
