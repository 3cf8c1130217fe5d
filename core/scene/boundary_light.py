"""Where the scanned surface turns at its open boundary, told by the light (beyond the paper).

The last sample before the range mesh ends is either on the face the mesh's last quad
spans (a sheet's free edge, the top row of a face: the face goes on beyond it) or on a
surface turned away from that face (a board's 1 mm rim seen at grazing incidence: the
face ends there).  The range alone does not tell them apart; the light does: on its own
face the boundary sample's value is about that of the sample next to it inside (the
interreflection evens out the change of direct light between the two columns), while a rim
lit face-on is several times brighter (5.1 times on the Mitsuba board, at most 1.13 times
on its faces and the sheets' edges).  :func:`turning_corners` compares them (median over
the captured lights).  docs/estimation.md, "Sheets, open meshes and unseen surfaces".
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from core.session import Rig

#: a boundary sample this many times brighter than the inside one, also once both are divided
#: by the direct irradiance the quad's plane would get, lies on a surface turned to the light
TURN_RATIO = 2.0


def turning_corners(points: np.ndarray, p_pix: np.ndarray, o_pix: np.ndarray, plane_normals: np.ndarray,
                    textures: Sequence[np.ndarray], lights: Sequence[int], rig: Rig,
                    ratio: float = TURN_RATIO) -> np.ndarray:
    """(m,) bool: boundary samples ``p_pix`` that are not on the plane of their quad.

    Parameters
    ----------
    points : (H, W, 3) mm, the range points.
    p_pix, o_pix : (m,) flat pixel indices of each boundary corner and of the corner inside
        the quad next to it (same row or column).
    plane_normals : (m, 3) unit normals of the quads' planes.
    textures : k (H, W, 3) captured values, of ``lights`` (k,).

    A corner turns when, over the lights that light both samples' plane, the medians of
    ``v_p / v_o`` and of ``(v_p / H_p) / (v_o / H_o)`` (v: the sum of the three channels, H:
    ``cos / d^2`` with the plane's normal) are both above ``ratio``; without such a light it
    does not.  (Darker is not told: the interreflection, a shadow or the albedo's texture
    darken a face's last sample as much.)
    """
    m = p_pix.shape[0]
    if m == 0 or len(lights) == 0:
        return np.zeros(m, bool)
    h, w = points.shape[:2]
    flat = points.reshape(-1, 3)
    raw = np.full((len(lights), m), np.nan)
    norm = np.full((len(lights), m), np.nan)
    for i, light in enumerate(lights):
        lw = rig.light_world(light)
        v = np.asarray(textures[i], dtype=np.float64).reshape(-1, 3).sum(axis=1)
        h_p = _plane_irradiance(flat[p_pix], plane_normals, lw[p_pix % w])
        h_o = _plane_irradiance(flat[o_pix], plane_normals, lw[o_pix % w])
        vp, vo = v[p_pix], v[o_pix]
        ok = (h_p > 0) & (h_o > 0) & (vp > 0) & (vo > 0) & np.isfinite(vp) & np.isfinite(vo)
        raw[i, ok] = vp[ok] / vo[ok]
        norm[i, ok] = raw[i, ok] * h_o[ok] / h_p[ok]
    seen = np.isfinite(raw).any(axis=0)
    out = np.zeros(m, bool)
    if seen.any():
        out[seen] = ((np.nanmedian(raw[:, seen], axis=0) > ratio)
                     & (np.nanmedian(norm[:, seen], axis=0) > ratio))
    return out


def _plane_irradiance(x: np.ndarray, n: np.ndarray, light: np.ndarray) -> np.ndarray:
    """(m,) ``max(0, n . l) / d^2`` of points ``x`` (m, 3) with normals ``n`` (m, 3), lights ``light`` (m, 3)."""
    to = light - x
    d2 = np.einsum("ij,ij->i", to, to)
    return np.maximum(np.einsum("ij,ij->i", n, to), 0.0) / (d2 * np.sqrt(d2))
