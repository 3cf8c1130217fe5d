"""Offline relit images: a pinhole camera's rays cast into the range mesh, hits shaded with the maps."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.relight.camera import PinholeCamera
from core.relight.relighter import Relighter, _unit
from core.scene import direct_radiance, dot
from core.session import srgb_encode, to_uint8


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
            g = relighter.indirect(relighter.irradiance(light), sides=relighter.side_irradiance(light))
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


def _fill_gaps(image: np.ndarray, hit: np.ndarray,
               known: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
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
