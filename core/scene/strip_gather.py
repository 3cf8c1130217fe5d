"""What a patch bordered by a boundary strip gathers at its corners inside the mesh.

A boundary strip (:meth:`RangeMesh.boundary_strips`) is part of its quad's patch: rays leave
from it too, so the patch's gathered irradiance G is a mean over the quad and the strip,
centred near the mesh's boundary.  That is what the boundary pixels want (they have no patch
beyond them), but a pixel one row or column inside takes the mean G of its four patches and
would read G from too far out (on the Mitsuba sheets, the second-to-last column's
interreflection 5 to 7 % low).  So those inner corners take G scaled by the share the quad's
own rays gather against the patch's whole (the rays' hit shares, cast with the form factors).
docs/estimation.md, "Sheets, open meshes and unseen surfaces".
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from core.scene.raycast import face_normals

#: the inner corners' scale stays within these (a patch whose rays nearly all miss is noise)
SCALE_RANGE = (0.5, 2.0)


def strip_share(vertices: np.ndarray, strips: tuple, patch_areas: np.ndarray) -> np.ndarray:
    """(P,) float64: the share of each patch's area (its quad and its strips) that is boundary strip.

    ``vertices`` (V, 3) the range mesh's; ``strips`` its ``(ext, faces, quad)`` boundary strips.
    """
    ext, faces, quad = strips
    strip: np.ndarray = np.zeros(patch_areas.shape[0])
    if len(faces):
        _, area = face_normals(np.concatenate([vertices, ext]), faces)
        strip = np.bincount(quad, weights=np.nan_to_num(area), minlength=patch_areas.shape[0]).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.nan_to_num(strip / (patch_areas + strip))


def corner_scale(patch_pixels: np.ndarray, n_pixels: int, has_strip: np.ndarray, own_share: np.ndarray | None,
                 row_sums: np.ndarray) -> np.ndarray:
    """(P, 4) float64 factor on each patch's G at each corner: 1 but at the corners inside the mesh (in
    four patches) of patches with a strip, where it is ``own_share / row_sums`` (each (P,): the share of
    the rays leaving the quad itself that F counts, and F's row sums), within :data:`SCALE_RANGE`."""
    scale = np.ones(patch_pixels.shape)
    if own_share is None or not np.any(has_strip):
        return scale
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(has_strip & (row_sums > 0) & np.isfinite(own_share), own_share / row_sums, 1.0)
    inner = np.bincount(patch_pixels.ravel(), minlength=n_pixels)[patch_pixels] == 4
    return np.where(inner, np.clip(r, *SCALE_RANGE)[:, None], 1.0)


def corner_incidence(patch_pixels: np.ndarray, n_pixels: int, scale: np.ndarray) -> sp.csr_matrix:
    """(n_pixels, P) csr: ``scale`` (P, 4) where a pixel is a patch's corner (the incidence matrix, scaled)."""
    rows, cols = patch_pixels.ravel(), np.repeat(np.arange(patch_pixels.shape[0]), 4)
    return sp.csr_matrix((scale.ravel(), (rows, cols)), shape=(n_pixels, patch_pixels.shape[0]))


def gathered_to_pixels(geom, g: np.ndarray, pixels: np.ndarray | None = None) -> np.ndarray:
    """(H, W, ...) float64 the patches' gathered irradiance ``g`` (P, ...) at the pixels: the mean over the
    patches sharing a pixel (with a finite value) of G at that corner
    (:attr:`SessionGeometry.corner_gather_scale`); NaN where there is none.  With ``pixels`` (n,) flat
    pixel indices: (n, ...) for those only."""
    v = np.asarray(g, dtype=np.float64)
    v2 = v.reshape(v.shape[0], -1)
    ok = np.isfinite(v2)
    h, w = geom.shape
    m, inc = corner_incidence(geom.patch_pixels, h * w, geom.corner_gather_scale), geom.incidence
    count = geom.pixel_patch_count.reshape(-1, 1).astype(np.float64)
    if pixels is not None:
        m, inc, count = m[pixels], inc[pixels], count[pixels]
    if ok.all():        # one count per pixel serves every column (the same sums, without two (n, k) arrays)
        out = m @ v2
        with np.errstate(invalid="ignore", divide="ignore"):
            out /= np.where(count > 0, count, np.nan)
    else:
        den = inc @ ok.astype(np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            out = (m @ np.where(ok, v2, 0.0)) / np.where(den > 0, den, np.nan)
    return out.reshape((geom.shape if pixels is None else (len(pixels),)) + v.shape[1:])
