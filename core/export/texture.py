"""The cylindrical texture atlas, hole filling and the estimate mask.

The atlas is the cylindrical map itself: texel (row h, column k) holds the
value of range pixel (h, k).  A vertex at pixel (h, k) gets the texel centre

    u = (k + 0.5) / W,   v_top = (h + 0.5) / H

(``v_top`` counts from the image's top row; OBJ's ``v`` is ``1 - v_top``,
glTF's is ``v_top``), so that sampling the texture at a vertex's UV returns
exactly its pixel's value.  Quads that close the cylinder (column W-1 to
column 0) use duplicates of the column-0 vertices with ``u`` one full turn
further, ``(W + 0.5) / W``: with the repeat wrap mode (glTF's default, and
what OBJ viewers do) the texture interpolates from the last column into the
first across the seam instead of running back across the whole atlas.

Pixels without an estimate (no surface, or a map value that is NaN) are
filled with the nearest estimated value for the texture and flagged in the
mask; a texture never holds NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from core.errors import InvalidInput
from core.rangemesh import RangeMesh

#: mask values: no surface here, a surface whose maps were filled, estimated
MASK_NO_SURFACE, MASK_FILLED, MASK_ESTIMATED = 0, 128, 255


def fill_nearest(values: np.ndarray, known: np.ndarray, *, what: str = "map") -> np.ndarray:
    """Replace every pixel outside ``known`` by the nearest known pixel's value.

    Parameters
    ----------
    values : (H, W) or (H, W, C) float.
    known : (H, W) bool, pixels holding a value (must be finite there).
    what : name used in the error message.

    Returns
    -------
    Array shaped like ``values``, float32, finite everywhere.

    Raises
    ------
    InvalidInput when no pixel is known.
    """
    v = np.asarray(values, dtype=np.float32)
    k = np.asarray(known, dtype=bool)
    if k.shape != v.shape[:2]:
        raise ValueError(f"known must be {v.shape[:2]}, got {k.shape}")
    if not k.any():
        raise InvalidInput(f"the {what} holds no estimated pixel: nothing to fill the texture from")
    if k.all():
        return v.copy()
    _, (ri, ci) = ndimage.distance_transform_edt(~k, return_indices=True)
    return v[ri, ci]


def known_pixels(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(H, W) bool: surface pixels whose value is finite in every channel."""
    v = np.asarray(values)
    fin = np.isfinite(v) if v.ndim == 2 else np.isfinite(v).all(axis=-1)
    return fin & np.asarray(valid, dtype=bool)


def estimate_mask(valid: np.ndarray, *known: np.ndarray) -> np.ndarray:
    """(H, W) uint8 mask: 255 every map estimated, 128 surface with a filled map, 0 no surface."""
    out = np.where(valid, MASK_ESTIMATED, MASK_NO_SURFACE).astype(np.uint8)
    filled = np.zeros(valid.shape, bool)
    for k in known:
        filled |= ~k
    out[valid & filled] = MASK_FILLED
    return out


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """The sRGB transfer function of linear values clipped to [0, 1] (float, same shape)."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """Inverse of :func:`srgb_encode` for values in [0, 1]."""
    x = np.asarray(encoded, dtype=np.float64)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4))


def to_uint8(x: np.ndarray) -> np.ndarray:
    """[0, 1] floats to uint8 (rounded, clipped)."""
    return np.round(np.clip(x, 0.0, 1.0) * 255.0).astype(np.uint8)


def to_uint16(x: np.ndarray) -> np.ndarray:
    """[0, 1] floats to uint16 (rounded, clipped)."""
    return np.round(np.clip(x, 0.0, 1.0) * 65535.0).astype(np.uint16)


@dataclass
class AtlasMesh:
    """The range mesh laid out on the cylindrical atlas.

    Attributes
    ----------
    positions : (V', 3) float64 mm; the range mesh's vertices that a triangle uses, then
        the seam duplicates.
    pixel : (V',) int64 flat pixel index ``h * W + k`` of each vertex.
    uv : (V', 2) float64, ``(u, v_top)`` (see the module docstring).
    faces : (F, 3) int64 into ``positions``; front faces towards the scan camera.
    n_original : number of vertices before the seam duplicates.
    """

    positions: np.ndarray
    pixel: np.ndarray
    uv: np.ndarray
    faces: np.ndarray
    n_original: int

    def uv_obj(self) -> np.ndarray:
        """(V', 2) UVs in OBJ's convention (v = 0 at the image's bottom row)."""
        return np.stack([self.uv[:, 0], 1.0 - self.uv[:, 1]], axis=1)


def atlas_mesh(mesh: RangeMesh) -> AtlasMesh:
    """Lay ``mesh`` out on the cylindrical atlas, duplicating the seam vertices.

    A triangle of a quad whose first corner is in the last column and whose
    other corners are in column 0 closes the cylinder; its column-0 corners
    are replaced by duplicates with ``u`` one turn further.
    """
    h, w = mesh.shape
    pix = mesh.pixel_of_vertex.astype(np.int64)
    faces = mesh.faces.copy()
    quad_col = mesh.quad_pixels[mesh.face_quad, 0] % w              # (F,)
    vert_col = pix[faces] % w                                        # (F, 3)
    seam = (quad_col == w - 1)[:, None] & (vert_col == 0) & (w > 1)
    dup_src = np.unique(faces[seam])
    n = pix.shape[0]
    dup_index = np.full(n, -1, np.int64)
    dup_index[dup_src] = n + np.arange(dup_src.shape[0])
    faces[seam] = dup_index[faces[seam]]
    pixel = np.concatenate([pix, pix[dup_src]])
    rows, cols = np.divmod(pixel, w)
    u = (cols + 0.5) / w
    u[n:] += 1.0
    v = (rows + 0.5) / h
    positions = np.concatenate([mesh.vertices, mesh.vertices[dup_src]])
    # keep only vertices a triangle uses (a valid pixel outside every quad is no surface)
    used = np.unique(faces)
    remap = np.full(positions.shape[0], -1, np.int64)
    remap[used] = np.arange(used.shape[0])
    uv = np.stack([u, v], axis=1)[used]
    return AtlasMesh(positions[used], pixel[used], uv, remap[faces], int(np.count_nonzero(used < n)))


def sample_texture(image: np.ndarray, uv_top: np.ndarray) -> np.ndarray:
    """Bilinear lookup of ``image`` at ``(u, v_top)`` with u repeating and v clamped.

    Parameters
    ----------
    image : (H, W, C) float.
    uv_top : (n, 2).

    Returns
    -------
    (n, C) float64.
    """
    img = np.asarray(image, dtype=np.float64)
    h, w = img.shape[:2]
    x = np.asarray(uv_top[:, 0]) * w - 0.5
    y = np.clip(np.asarray(uv_top[:, 1]) * h - 0.5, 0.0, h - 1.0)
    x0 = np.floor(x).astype(np.int64)
    y0 = np.minimum(np.floor(y).astype(np.int64), h - 2) if h > 1 else np.zeros_like(x0)
    fx, fy = x - x0, y - y0
    x1 = (x0 + 1) % w
    x0 = x0 % w
    y1 = np.minimum(y0 + 1, h - 1)
    top = img[y0, x0] * (1 - fx)[:, None] + img[y0, x1] * fx[:, None]
    bot = img[y1, x0] * (1 - fx)[:, None] + img[y1, x1] * fx[:, None]
    return top * (1 - fy)[:, None] + bot * fy[:, None]
