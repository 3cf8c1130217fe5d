"""Relighting the virtualized object under a virtual point light (METHOD.md, "Relighting").

The object is its range mesh (one vertex per valid range pixel) with the
parameter maps (diffuse albedo rho, specular Ks, roughness sigma) and the
estimated normals at the vertices.  A point light of the rig's intensity
``I`` at any position gives, per vertex,

    value = V_shadow * direct_radiance(N, V, L, d, rho, Ks, sigma, I) + (rho / pi) * G

where the direct term is the contract's Torrance-Sparrow formula
(:func:`core.shading.direct_radiance`), ``V_shadow`` is 0 where the segment to
the light is blocked by the range mesh (embree), and ``G`` is the irradiance
arriving by diffuse interreflection: on the mesh's quads (patches),
``B = rho (H + F B)`` with ``H`` the direct irradiance and ``F`` the patch
form factors (:func:`core.radiosity.solve`), ``G = F B``, averaged from the
quads to the vertices they share.  This is the model the estimation inverts.

:class:`Relighter` shades every vertex (fast enough for an interactive view
when shadows and interreflection are computed once per light and kept);
:func:`render` ray-casts a pinhole camera into the range mesh and shades the
hit points with the maps interpolated across the hit triangle.  The paper's
Fig. 12 set-up is :func:`view_camera` with :data:`FIG12_LIGHT_MM`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from core import radiosity
from core.errors import InvalidInput
from core.export.texture import fill_nearest, known_pixels
from core.formfactors import DEFAULT_RAYS_PER_PATCH, patch_form_factors
from core.rangemesh import RangeMesh
from core.rig import rotation_y
from core.shading import direct_radiance, dot

#: the paper's Fig. 12: the light (mm) relative to the object centre, in the viewer's frame
FIG12_LIGHT_MM = (0.0, 0.0, 200.0)
#: named views: rotation of the object about its vertical axis, degrees (right-handed about +Y).
#: "left" turns the object's front (+Z) to the viewer's left (-X), "right" to the viewer's right.
VIEWS = {"front": 0.0, "left": -90.0, "right": 90.0}
#: roughness (radians) used where no roughness map exists (Ks is then 0 and it has no effect)
DEFAULT_SIGMA = 0.2


class Geometry:
    """What relighting needs of the range scan: points, normals, the patch mesh, form factors.

    Parameters
    ----------
    points : (H, W, 3) float mm; NaN where invalid.
    normals : (H, W, 3) unit estimated normals; NaN where unknown.
    mesh : the range mesh of ``points``.
    form_factors : optional precomputed (Q, Q) csr patch form factors; else
        computed on first use with ``rays_per_patch`` rays and ``seed``.
    """

    def __init__(self, points: np.ndarray, normals: np.ndarray, mesh: RangeMesh,
                 form_factors: sp.csr_matrix | None = None, *, rays_per_patch: int = DEFAULT_RAYS_PER_PATCH,
                 seed: int = 0):
        self.points = np.asarray(points, dtype=np.float64)
        self.normals = np.asarray(normals, dtype=np.float64)
        self.mesh = mesh
        self.valid = ~np.isnan(self.points[..., 0])
        self.rays_per_patch = int(rays_per_patch)
        self.seed = seed
        self._ff = form_factors

    def quad_normals(self) -> np.ndarray:
        """(Q, 3) unit: mean estimated normal of each quad's corners (towards the camera)."""
        n = self.normals.reshape(-1, 3)[self.mesh.quad_pixels]
        m, _ = _unit(np.nansum(n, axis=1))
        return np.nan_to_num(m)

    def form_factors(self) -> sp.csr_matrix:
        """(Q, Q) csr patch form factors between the mesh's quads (computed once)."""
        if self._ff is None:
            self._ff = patch_form_factors(self.mesh.scene(), self.mesh.face_quad, self.mesh.n_quads,
                                          self.rays_per_patch, np.random.default_rng(self.seed),
                                          patch_normals=self.quad_normals())
        return self._ff


def session_geometry(session, *, rays_per_patch: int = DEFAULT_RAYS_PER_PATCH, seed: int = 0):
    """The shared geometry of a session folder (:class:`core.geometry.SessionGeometry`).

    Normals, range mesh and patch form factors are the estimation's own (the
    form factors cached on disk in the session folder), so relighting and
    residuals use exactly the model the maps were estimated with.  It has the
    attributes of :class:`Geometry` (``points``, ``normals``, ``mesh``,
    ``valid``, ``form_factors()``).
    """
    from core.geometry import SessionGeometry
    return SessionGeometry(session, rays_per_patch=rays_per_patch, seed=seed)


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

    Missing map values (NaN) are filled from the nearest estimated pixel.

    Attributes
    ----------
    x : (V, 3) float64 mm, vertex positions (``geometry.mesh.vertices``).
    n : (V, 3) float64 unit normals (the estimated ones; the vertex's
        triangle normals where the estimate is missing).
    rho, ks : (V, 3) float64.  sigma : (V,) float64.
    """

    def __init__(self, geometry: Geometry, albedo: np.ndarray, specular: np.ndarray | None,
                 roughness: np.ndarray | None, intensity: float, *, lift_mm: float | None = None):
        mesh = geometry.mesh
        if mesh.n_triangles == 0:
            raise InvalidInput("the range image has no four neighbouring valid pixels: nothing to relight")
        self.geometry = geometry
        self.mesh = mesh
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
        # quad <- vertex mean (Q, V) and vertex <- quad mean (V, Q)
        rows = np.repeat(np.arange(nq), 4)
        self._quad_mean = sp.csr_matrix((np.full(4 * nq, 0.25), (rows, q.ravel())), shape=(nq, self.x.shape[0]))
        inc = sp.csr_matrix((np.ones(4 * nq), (q.ravel(), rows)), shape=(self.x.shape[0], nq))
        cnt = np.asarray(inc.sum(axis=1)).ravel()
        with np.errstate(divide="ignore"):
            self._vertex_mean = sp.diags(np.where(cnt > 0, 1.0 / np.maximum(cnt, 1), 0.0)) @ inc
        self.rho_quad = self._quad_mean @ self.rho

    @classmethod
    def from_session(cls, session, results: str = "results", geometry: Geometry | None = None,
                     **kw) -> "Relighter":
        """A relighter for a session folder and its maps in ``results``.

        Raises
        ------
        InvalidInput when the folder holds no maps (names the folder).
        """
        maps = session.maps(results)
        if not maps.exists() or maps.albedo is None:
            raise InvalidInput(f"{maps.folder}: no albedo.exr (no {results!r} maps: run the estimation first, "
                               f"or pass --results with one of {session.result_folders() or 'none'})")
        geometry = geometry or session_geometry(session)
        return cls(geometry, maps.albedo, maps.specular, maps.roughness, session.rig.light_intensity, **kw)

    def _vertex_normals(self, est: np.ndarray) -> np.ndarray:
        """Estimated normals; where missing, the mean of the vertex's triangle normals."""
        n = np.asarray(est, dtype=np.float64).copy()
        bad = ~np.isfinite(n).all(axis=1)
        if np.any(bad):
            from core.raycast import face_normals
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

    def irradiance(self, light_mm: np.ndarray, visible: np.ndarray | None = None) -> np.ndarray:
        """(V,) direct irradiance ``I cos(theta_i) / d^2`` at the vertices, 0 where shadowed or behind."""
        lv, d = self.light_vectors(light_mm)
        cos = np.maximum(dot(self.n, lv), 0.0)
        vis = self.visible(light_mm) if visible is None else visible
        return np.where(vis, self.intensity * cos / np.square(d), 0.0)

    def indirect(self, irradiance: np.ndarray, *, tol: float = 1e-4) -> np.ndarray:
        """Irradiance arriving by diffuse interreflection, at the vertices.

        Parameters
        ----------
        irradiance : (V,) or (V, A) direct irradiance H at the vertices, for
            A independent light positions.

        Returns
        -------
        (V, 3) or (V, A, 3) float64 G (contract irradiance units): the
        vertex's reflected interreflected light is ``rho / pi * G``.
        """
        h = np.asarray(irradiance, dtype=np.float64)
        single = h.ndim == 1
        hv = h[:, None] if single else h
        F = self.geometry.form_factors()
        hq = self._quad_mean @ hv                                   # (Q, A)
        e = np.repeat(hq[:, :, None], 3, axis=2)                    # (Q, A, 3)
        if F.nnz == 0:
            g_q = np.zeros_like(e)
        else:
            b = radiosity.solve(F, self.rho_quad, irradiance=e, tol=tol, max_iter=500)
            g_q = (F @ b.reshape(b.shape[0], -1)).reshape(b.shape)
        g = (self._vertex_mean @ g_q.reshape(g_q.shape[0], -1)).reshape(self.n_vertices, -1, 3)
        return g[:, 0] if single else g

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
                indirect = self.indirect(self.irradiance(light_mm, None if shadows else dot(self.n, lv) > 0))
            facing = dot(self.n, vv) > 0
            out += np.where(facing[:, None], self.rho / np.pi * indirect, 0.0)
        return out


# ------------------------------------------------------------------ cameras and images
@dataclass
class PinholeCamera:
    """A pinhole camera looking from ``eye`` at ``target`` (mm), +Y up.

    Attributes
    ----------
    eye, target : (3,) mm.  fov_deg : vertical field of view, degrees.
    width, height : image size in pixels.
    """

    eye: np.ndarray
    target: np.ndarray
    fov_deg: float
    width: int
    height: int

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Origins (h w, 3) and unit directions (h w, 3) through the pixel centres, top row first."""
        fwd, _ = _unit(np.asarray(self.target, float) - np.asarray(self.eye, float))
        up0 = np.array([0.0, 1.0, 0.0]) if abs(fwd[1]) < 0.99 else np.array([0.0, 0.0, 1.0])
        right, _ = _unit(np.cross(fwd, up0))
        up = np.cross(right, fwd)
        t = np.tan(np.deg2rad(self.fov_deg) / 2.0)
        ys = (1.0 - 2.0 * (np.arange(self.height) + 0.5) / self.height) * t
        xs = (2.0 * (np.arange(self.width) + 0.5) / self.width - 1.0) * t * self.width / self.height
        d = fwd[None, None] + xs[None, :, None] * right + ys[:, None, None] * up
        d, _ = _unit(d.reshape(-1, 3))
        return np.broadcast_to(np.asarray(self.eye, float), d.shape).copy(), d


def object_centre(relighter: Relighter) -> np.ndarray:
    """(3,) mm: centre of the bounding box of the range points."""
    return (relighter.x.min(axis=0) + relighter.x.max(axis=0)) / 2.0


def parse_view(view: str | float) -> float:
    """A view name (``front``, ``left``, ``right``) or an angle in degrees -> object rotation, degrees."""
    if isinstance(view, (int, float)):
        return float(view)
    key = str(view).strip().lower()
    if key in VIEWS:
        return VIEWS[key]
    try:
        a = float(key)
    except ValueError:
        raise InvalidInput(f"unknown view (--view) {view!r}: use front, left, right or an angle in degrees") from None
    if not np.isfinite(a):
        raise InvalidInput(f"view angle (--view) must be finite, got {view!r}")
    return a


def view_camera(relighter: Relighter, view: str | float = "front", light_mm=FIG12_LIGHT_MM,
                size: tuple[int, int] = (512, 512), fov_deg: float = 30.0) -> tuple[PinholeCamera, np.ndarray]:
    """The paper's Fig. 12 set-up: the object turned about its vertical axis, viewer and light fixed.

    In the viewer's frame the object centre is the origin, the camera is on
    +Z looking at it and the light is at ``light_mm``.  Turning the object by
    ``a`` degrees is the same as turning camera and light by ``-a`` about the
    vertical axis through the object centre, which is what is returned (the
    object stays in its world frame, so the maps and the mesh are untouched).

    Returns
    -------
    camera : the pinhole camera, framing the object's bounding sphere.
    light : (3,) mm, the light's world position.
    """
    a = parse_view(view)
    centre = object_centre(relighter)
    radius = float(np.max(np.linalg.norm(relighter.x - centre, axis=1)))
    w, h = size
    half = np.deg2rad(fov_deg) / 2.0
    if w < h:  # the horizontal field is the narrower one
        half = np.arctan(np.tan(half) * w / h)
    dist = 1.05 * radius / np.sin(half)
    rot = rotation_y(np.deg2rad([-a]))[0]
    eye = centre + rot @ np.array([0.0, 0.0, dist])
    light = centre + rot @ np.asarray(light_mm, dtype=np.float64)
    return PinholeCamera(eye, centre, fov_deg, w, h), light


@dataclass
class Rendering:
    """An offline image.

    Attributes
    ----------
    image : (h, w, 3) float64 linear values (contract units); 0 off the object.
    mask : (h, w) bool, pixels showing the object.
    filled : (h, w) bool, pixels of ``mask`` where the scan has no surface (a gap of
        the range mesh, e.g. what the beak hid from the scanner, seen through from
        this viewpoint: the ray meets the mesh's back or, inside the outline,
        nothing), filled from the nearest front-facing pixel; None when nothing was
        filled.
    """

    image: np.ndarray
    mask: np.ndarray
    filled: np.ndarray | None = None

    def to_uint8(self, exposure: float | None = None) -> np.ndarray:
        """(h, w, 3) uint8 sRGB; ``exposure`` scales values before encoding (default: the
        99.5th percentile of the object's pixels maps to 1)."""
        from core.export.texture import srgb_encode, to_uint8
        if exposure is None:
            vals = self.image[self.mask]
            top = float(np.percentile(vals.max(axis=1), 99.5)) if vals.size else 0.0
            exposure = 1.0 / top if top > 0 else 1.0
        return to_uint8(srgb_encode(self.image * exposure))


def render(relighter: Relighter, camera: PinholeCamera, light_mm: np.ndarray, *, shadows: bool = True,
           interreflection: bool = True) -> Rendering:
    """Ray-cast ``camera`` into the range mesh and shade every hit point.

    The normals, maps and interreflected irradiance are interpolated
    barycentrically from the hit triangle's vertices (range pixels); the
    direct term, its shadow ray and the view vector are evaluated at the hit
    point itself.
    """
    light = np.asarray(light_mm, dtype=np.float64)
    org, dirs = camera.rays()
    scene = relighter.mesh.scene()
    hits = scene.first_hit(org, dirs)
    sel = np.nonzero(hits.hit)[0]
    img = np.zeros((org.shape[0], 3))
    if sel.size:
        tri = relighter.mesh.faces[hits.prim[sel]]                     # (m, 3) vertex ids
        wts = np.stack([1.0 - hits.u[sel] - hits.v[sel], hits.u[sel], hits.v[sel]], axis=1)

        def interp(a: np.ndarray) -> np.ndarray:
            return np.einsum("mk,mk...->m...", wts, a[tri])

        x = scene.points(hits)[sel]
        n, norm = _unit(interp(relighter.n))
        vv = -dirs[sel]
        flip = dot(n, vv) < 0          # the mesh's back: a gap or a thin sheet's unscanned side
        n[norm == 0] = vv[norm == 0]
        lv, d = _unit(light - x)
        val = direct_radiance(n, vv, lv, d, interp(relighter.rho), interp(relighter.ks),
                              np.maximum(interp(relighter.sigma), 1e-4), relighter.intensity)
        if shadows:
            val *= relighter.visible(light, x, n)[:, None]
        if interreflection:
            g = relighter.indirect(relighter.irradiance(light))
            val += interp(relighter.rho) / np.pi * interp(g)
        val[flip] = 0.0
        img[sel] = val
        known = np.zeros(org.shape[0], bool)
        known[sel[~flip]] = True
    else:
        known = np.zeros(org.shape[0], bool)
    shape = (camera.height, camera.width)
    image, mask, filled = _fill_gaps(img.reshape(shape + (3,)), hits.hit.reshape(shape), known.reshape(shape))
    return Rendering(image, mask, filled)


def _fill_gaps(image: np.ndarray, hit: np.ndarray, known: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Fill the pixels that see no scanned surface from the nearest front-facing pixel.

    A ray through a gap of the range mesh (surface the scanner never saw, such as
    the head behind the beak's rim, seen from a viewpoint the scanner did not
    have) either reaches the back of the mesh's far side or, inside the object's
    outline, misses it.  Both kinds take the nearest front-facing pixel's value
    and are flagged; so does the unscanned back of a thin sheet.

    Returns
    -------
    image (h, w, 3), mask (h, w) bool, filled (h, w) bool or None.
    """
    from scipy import ndimage
    if not known.any():
        return image, hit, None
    gap = (ndimage.binary_fill_holes(known) | hit) & ~known
    if not gap.any():
        return image, hit, None
    _, (iy, ix) = ndimage.distance_transform_edt(~known, return_indices=True)
    out = image.copy()
    out[gap] = image[iy[gap], ix[gap]]
    return out, hit | gap, gap
