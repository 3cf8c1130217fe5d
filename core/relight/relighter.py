"""Relighting the virtualized object under a virtual point light (docs/method.md, "Relighting and residuals").

:class:`Relighter` holds the range mesh (one vertex per valid range pixel), the maps (rho, Ks,
sigma) and normals at the vertices, and gives per vertex, for a light of the rig's intensity,
``value = V_shadow * direct_radiance(N, V, L, d, rho, Ks, sigma, I) + (rho / pi) * G``
(:func:`core.scene.shading.direct_radiance`; ``V_shadow`` an embree occlusion ray; ``G = F B`` with
``B = rho (H + F B)`` solved on the quads and the completed back sides, whose albedo is their
nearest scanned neighbour's, :func:`core.scene.radiosity.solve`, averaged to the vertices).
This is the model the estimation inverts.  Shadows and ``G`` can be kept per light
for an interactive view; :func:`core.relight.render.render` ray-casts a pinhole camera.
docs/relighting_export.md, "Model".
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from core.errors import InvalidInput, InvalidSession
from core.scene import SessionGeometry, direct_radiance, dot, radiosity, session_geometry
from core.scene.completion import Completion, completion
from core.scene.strip_gather import corner_incidence
from core.session import fill_nearest, known_pixels
from core.session.provenance import require_inputs
from core.session.results import absent_map, read_together
from core.textlist import names

#: roughness (radians) used where no roughness map exists (Ks is then 0 and it has no effect)
DEFAULT_SIGMA = 0.2


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(v, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n[..., None], n


class Relighter:
    """The object's vertices with their parameters, ready to be lit.

    Parameters
    ----------
    geometry : the range scan's normals, mesh and form factors.
    albedo : (H, W, 3) float, rho; NaN where not estimated.
    specular : (H, W, 3) float Ks, or None (no specular lobe).
    roughness : (H, W) float sigma (radians), or None.
    intensity : light strength times camera gain (contract units).
    lift_mm : shadow rays start this far above the surface along N; default
        half the mesh's median edge (as the measurability prediction).
    capture_lights : the candidates the textures were captured under (``from_session``: the session's);
        the completed sides behind completed sides are those these reach, as in the estimation.

    Missing map values (NaN) are filled from the nearest estimated pixel.

    Attributes
    ----------
    x : (V, 3) float64 mm, vertex positions (``geometry.mesh.vertices``).
    n : (V, 3) float64 unit normals (the estimated ones; the vertex's
        triangle normals where the estimate is missing).
    rho, ks : (V, 3) float64.  sigma : (V,) float64.
    """

    def __init__(self, geometry: SessionGeometry, albedo: np.ndarray, specular: np.ndarray | None,
                 roughness: np.ndarray | None, intensity: float, *, lift_mm: float | None = None,
                 capture_lights: Sequence[int] = ()):
        mesh = geometry.mesh
        self.capture_lights = [int(x) for x in capture_lights]
        if mesh.n_triangles == 0:
            raise InvalidInput("the range image has no four neighbouring valid pixels: nothing to relight")
        self.geometry = geometry
        self.mesh = mesh
        #: the albedo map's file (``from_session``), named when its albedo makes the interreflection diverge
        self.albedo_file = None
        self.intensity = float(intensity)
        valid = geometry.valid
        pix = mesh.pixel_of_vertex
        h, w = mesh.shape
        self.x = mesh.vertices.astype(np.float64)
        self.n = self._vertex_normals(geometry.normals.reshape(-1, 3)[pix])

        def per_vertex(a: np.ndarray | None, c: int, default: float, what: str) -> np.ndarray:
            if a is None:
                return np.full((pix.shape[0], c), default)
            a = np.asarray(a, dtype=np.float64).reshape(h, w, c)
            known = known_pixels(a, valid)
            if not known.any() and what != "albedo map":
                # e.g. a matte object: no specular lobe was ever fitted (export does the same)
                return np.full((pix.shape[0], c), default)
            filled = fill_nearest(a, known, what=what)
            return filled.reshape(-1, c)[pix].astype(np.float64)

        if albedo is None:
            raise InvalidInput("no albedo map: estimate the reflectance first")
        self.rho = per_vertex(albedo, 3, 0.0, "albedo map")
        self.ks = per_vertex(specular, 3, 0.0, "specular map")
        self.sigma = np.maximum(per_vertex(roughness, 1, DEFAULT_SIGMA, "roughness map")[:, 0], 1e-4)
        self.lift = 0.5 * mesh.median_edge_mm if lift_mm is None else float(lift_mm)
        q = mesh.quad_vertices
        nq = q.shape[0]
        # quad <- vertex mean (Q, V)
        rows = np.repeat(np.arange(nq), 4)
        self._quad_mean = sp.csr_matrix((np.full(4 * nq, 0.25), (rows, q.ravel())), shape=(nq, self.x.shape[0]))
        self.rho_quad = self._quad_mean @ self.rho

    @classmethod
    def from_session(cls, session, results: str = "results", geometry: SessionGeometry | None = None,
                     **kw) -> Relighter:
        """A relighter for a session folder and its maps in ``results``.

        Raises
        ------
        InvalidInput when the folder holds no maps (names the folder); ResultsMismatch when they are of other
        geometry (:func:`core.session.provenance.require_inputs`).
        """
        require_inputs(session, results)
        maps = read_together(session.maps(results))     # the lobe of the albedo's estimation, read before the geometry
        if not maps.exists() or maps.albedo is None:
            others = names(session.result_folders())
            raise InvalidInput(f"{maps.folder}: {absent_map(maps.folder)} (no {results!r} maps: run the estimation "
                               f"first, or name another results folder: {others})")
        if not known_pixels(maps.albedo, session.valid).any():
            raise InvalidInput(f"{maps.folder / 'albedo.exr'}: holds no estimated pixel (NaN on every surface "
                               f"pixel): nothing to relight")
        geometry = geometry or session_geometry(session)
        kw.setdefault("capture_lights", session.lights)
        out = cls(geometry, maps.albedo, maps.specular, maps.roughness, session.rig.light_intensity, **kw)
        out.albedo_file = maps.folder / "albedo.exr"
        return out

    def _vertex_normals(self, est: np.ndarray) -> np.ndarray:
        """Estimated normals; where missing, the mean of the vertex's triangle normals."""
        n = np.asarray(est, dtype=np.float64).copy()
        bad = ~np.isfinite(n).all(axis=1)
        if np.any(bad):
            from core.scene import face_normals
            fn, area = face_normals(self.mesh.vertices, self.mesh.faces)
            fn = np.nan_to_num(fn) * np.nan_to_num(area)[:, None]
            acc = np.zeros_like(n)
            for k in range(3):
                np.add.at(acc, self.mesh.faces[:, k], fn)
            acc, norm = _unit(acc)
            n[bad] = np.where((norm[bad] > 0)[:, None], acc[bad], 0.0)
        return n

    @property
    def n_vertices(self) -> int:
        return int(self.x.shape[0])

    # ---------------------------------------------------------------- light
    def light_vectors(self, light_mm: np.ndarray, points: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Unit L (n, 3) and distance d (n,) mm from ``points`` (default the vertices) to the light.

        ``light_mm`` is (3,) or one position per point (n, 3).
        """
        x = self.x if points is None else points
        return _unit(np.asarray(light_mm, dtype=np.float64) - x)

    def visible(self, light_mm: np.ndarray, points: np.ndarray | None = None,
                normals: np.ndarray | None = None) -> np.ndarray:
        """(n,) bool: the light is in front (``N.L > 0``) and the segment to it is not blocked."""
        x = self.x if points is None else points
        n = self.n if normals is None else normals
        lv, d = self.light_vectors(light_mm, x)
        front = dot(n, lv) > 0
        idx = np.nonzero(front)[0]
        out = np.zeros(x.shape[0], bool)
        if idx.size:
            org = x[idx] + self.lift * n[idx]
            seg, dist = _unit((np.broadcast_to(light_mm, x.shape)[idx]) - org)
            out[idx] = ~self.mesh.scene().occluded(org, seg, dist)
        return out

    def irradiance(self, light_mm: np.ndarray, visible: np.ndarray | None = None, points: np.ndarray | None = None,
                   normals: np.ndarray | None = None) -> np.ndarray:
        """(n,) direct irradiance ``I cos(theta_i) / d^2`` at ``points`` facing ``normals`` (default the
        vertices), 0 where shadowed (``visible``, default a shadow ray each) or behind."""
        n = self.n if normals is None else normals
        lv, d = self.light_vectors(light_mm, points)
        cos = np.maximum(dot(n, lv), 0.0)
        vis = self.visible(light_mm, points, normals) if visible is None else visible
        return np.where(vis, self.intensity * cos / np.square(d), 0.0)

    @cached_property
    def _vertex_mean(self) -> sp.csr_matrix:
        """(V, Q) G at the vertices from the quads': the mean over a vertex's quads of G at that corner
        (:mod:`core.scene.strip_gather`; needs the form factors)."""
        q = self.mesh.quad_vertices
        cnt = np.bincount(q.ravel(), minlength=self.x.shape[0])
        inc = corner_incidence(q, self.x.shape[0], self.geometry.corner_gather_scale)
        return sp.diags(np.where(cnt > 0, 1.0 / np.maximum(cnt, 1), 0.0)) @ inc

    @cached_property
    def completion(self) -> Completion | None:
        """The completed back sides (:func:`core.scene.completion.completion`), None when there is none."""
        # the sides behind completed sides as the estimation completes them: those the captured lights reach
        everywhere = np.arange(self.geometry.n_patches)
        return completion(self.geometry, self.geometry.form_factors(),
                          deep_light_rows=[(light, everywhere) for light in self.capture_lights])

    @cached_property
    def _system(self) -> tuple[sp.csr_matrix, np.ndarray, sp.csr_matrix]:
        """The radiosity system's form factors and albedo (the quads, then the completed back sides),
        and its rows of the quads (what they gather)."""
        F, comp = self.geometry.form_factors(), self.completion
        if comp is None:
            return F, self.rho_quad, F
        full = sp.bmat([[F, comp.f_in], [comp.f_front, comp.f_back]], format="csr")
        return full, np.concatenate([self.rho_quad, self.rho_quad[comp.neighbour]]), full[:F.shape[0]]

    def side_irradiance(self, light_mm: np.ndarray, *, shadows: bool = True) -> np.ndarray:
        """(C,) direct irradiance of the completed back sides (their patches' centroids, facing the
        other way) from a light at ``light_mm`` (3,), shadowed or not; (0,) without completion."""
        comp = self.completion
        if comp is None:
            return np.zeros(0)
        x, n = self.geometry.patch_centroids[comp.sides], -self.geometry.patch_normals[comp.sides]
        return self.irradiance(light_mm, None if shadows else np.ones(len(x), bool), x, n)

    def indirect(self, irradiance: np.ndarray, *, tol: float = 1e-4, sides: np.ndarray | None = None) -> np.ndarray:
        """Irradiance arriving by diffuse interreflection, at the vertices.

        Parameters
        ----------
        irradiance : (V,) or (V, A) direct irradiance H at the vertices, for
            A independent light positions.
        sides : (C,) or (C, A) direct irradiance of the completed back sides
            (:meth:`side_irradiance`); None: they are lit only by the object.

        The completed back sides (:attr:`completion`) take part in the solve with
        their neighbours' albedo, as in the estimation.

        Returns
        -------
        (V, 3) or (V, A, 3) float64 G (contract irradiance units): the
        vertex's reflected interreflected light is ``rho / pi * G``.
        """
        h = np.asarray(irradiance, dtype=np.float64)
        single = h.ndim == 1
        hv = h[:, None] if single else h
        F, rho, f_quads = self._system
        e = np.repeat((self._quad_mean @ hv)[:, :, None], 3, axis=2)     # (Q, A, 3)
        nq = e.shape[0]
        comp = self.completion
        if comp is not None:
            hc = np.zeros(comp.n_sides) if sides is None else np.asarray(sides, np.float64)
            hc = np.broadcast_to(hc.reshape(comp.n_sides, -1), (comp.n_sides, hv.shape[1]))
            e = np.concatenate([e, np.repeat(hc[:, :, None], 3, axis=2)])
        if F.nnz == 0:
            g_q = np.zeros_like(e[:nq])
        else:
            b = self._solve(F, rho, e, tol)
            g_q = (f_quads @ b.reshape(b.shape[0], -1)).reshape((nq,) + b.shape[1:])
        g = (self._vertex_mean @ g_q.reshape(nq, -1)).reshape(self.n_vertices, -1, 3)
        return g[:, 0] if single else g

    def _solve(self, F: sp.csr_matrix, rho: np.ndarray, e: np.ndarray, tol: float) -> np.ndarray:
        """:func:`core.scene.radiosity.solve`; an albedo whose interreflection diverges names its map."""
        try:
            return radiosity.solve(F, rho, irradiance=e, tol=tol, max_iter=500)
        except radiosity.NotConverged as err:
            if self.albedo_file is None:
                raise
            # the reader takes albedos up to 10 (a map in percent is refused), but rho F must stay below 1
            raise InvalidSession(self.albedo_file, f"its albedo (up to {float(np.max(rho)):.3g}) makes the "
                                                   f"interreflection diverge ({err}): relight it without "
                                                   "interreflection, or estimate it anew") from None

    def shade(self, light_mm: np.ndarray, eye_mm: np.ndarray, *, shadows: bool = True,
              interreflection: bool = True, visible: np.ndarray | None = None,
              indirect: np.ndarray | None = None) -> np.ndarray:
        """Per-vertex pixel values under a point light, seen from ``eye_mm``.

        Parameters
        ----------
        light_mm : (3,) or (V, 3) light position(s), mm, world frame.
        eye_mm : (3,) or (V, 3) viewpoint(s), mm.
        shadows : cast shadows (keyword only).
        interreflection : add the interreflected light.
        visible : precomputed :meth:`visible` for this light (kept across
            frames of an interactive view), else computed now.
        indirect : precomputed :meth:`indirect` ``G`` (V, 3), else solved now.

        Returns
        -------
        (V, 3) float64 linear values (contract units); 0 where the vertex
        faces away from the eye.
        """
        lv, d = self.light_vectors(light_mm)
        vv, _ = _unit(np.asarray(eye_mm, dtype=np.float64) - self.x)
        out = direct_radiance(self.n, vv, lv, d, self.rho, self.ks, self.sigma, self.intensity)
        if shadows:
            vis = self.visible(light_mm) if visible is None else visible
            out *= vis[:, None]
        if interreflection:
            if indirect is None:
                one = np.ndim(light_mm) == 1
                indirect = self.indirect(self.irradiance(light_mm, None if shadows else dot(self.n, lv) > 0),
                                         sides=self.side_irradiance(light_mm, shadows=shadows) if one else None)
            facing = dot(self.n, vv) > 0
            out += np.where(facing[:, None], self.rho / np.pi * indirect, 0.0)
        return out

