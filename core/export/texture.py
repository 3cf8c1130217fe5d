"""The cylindrical texture atlas: UVs, seam vertices, texture sampling.

Texel (row h, column k) holds range pixel (h, k); a vertex there gets the texel centre
``u = (k + 0.5) / W``, ``v_top = (h + 0.5) / H`` (OBJ's ``v`` is ``1 - v_top``, glTF's
``v_top``).  Quads closing the cylinder use duplicates of the column-0 vertices at
``u = (W + 0.5) / W`` (textures repeat in u).  Pixels without an estimate are filled with the
nearest estimated value and flagged in the mask: a texture never holds NaN.
docs/relighting_export.md, "Export".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.scene import RangeMesh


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
