"""Does a range image agree with its rig?  Every measured point must lie on its pixel's camera ray.

The contract (docs/session_format.md, "Frames"): pixel (h, k) shows the
surface point its camera ray meets; the rays of column k leave the camera at head angle
``phi_k`` and aim at the rotation axis, row h at height ``range_rows_mm`` (evenly spaced,
row centres).  A range whose points lie elsewhere belongs to another rig: a wrong column
start or step, a flipped turn, other units or axes, a camera moved.  Everything computed
from it (view and light vectors, normals, shadows) would be wrong without a sign.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.errors import InvalidSession
from core.session.rig import Rig

#: a point may lie this far (mm) off its pixel's camera ray, plus OFF_RAY_PITCHES row pitches and half the column's
#: width at the point's distance from the axis (a renderer may jitter its rays within the pixel)
OFF_RAY_MM = 1.0
OFF_RAY_PITCHES = 3.0
#: the share of measured points that may lie off their rays before the range is refused
OFF_RAY_SHARE = 0.1


def ray_offsets(points: np.ndarray, rig: Rig, *, rows_known: bool) -> tuple[np.ndarray, np.ndarray]:
    """Distances (H, W) mm of ``points`` (H, W, 3) from their pixels' camera rays, and depth along them.

    With ``rows_known`` false only the offset from the column's plane (the plane through
    the camera and the axis) counts; depth (H, W) is mm from the camera towards the axis.
    """
    cam = rig.camera_world()[None, :, :]                              # (1, W, 3)
    if rows_known:
        u = rig.camera_rays(points.shape[0])[1]                       # (H, W, 3)
    else:
        u = np.broadcast_to(-cam * np.array([1.0, 0.0, 1.0]), points.shape)
        u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    rel = points - cam
    depth = np.einsum("hwj,hwj->hw", rel, u)
    off = rel - depth[..., None] * u
    if not rows_known:
        off[..., 1] = 0.0
    return np.linalg.norm(off, axis=-1), depth


def check_range_in_view(path: Path, points: np.ndarray, ok: np.ndarray, rig: Rig) -> None:
    """InvalidSession naming ``path`` unless the measured points (``ok``) lie in front of and on their rays."""
    rows_known = "range_rows_mm" in rig.extra
    offset, depth = ray_offsets(points, rig, rows_known=rows_known)
    n = int(ok.sum())
    behind = ok & ~(depth > 0)
    if behind.any():
        raise InvalidSession(path, f"{int(behind.sum())} of {n} measured points lie behind the camera of their "
                                   "column: the rig's camera_head_mm or column_angles_deg do not match this range")
    heights = rig.row_heights(max(points.shape[0], 2))
    angles = np.deg2rad(np.asarray(rig.column_angles_deg, np.float64))
    step = float(np.median(np.abs(np.diff(angles)))) if angles.size > 1 else 0.0
    radius = np.hypot(points[..., 0], points[..., 2])                 # (H, W) mm from the axis
    # (H, W) mm: rows' pitches, and half a column's width at the point (a ray jittered within its pixel)
    tol = OFF_RAY_MM + OFF_RAY_PITCHES * abs(float(heights[0] - heights[1])) + 0.5 * step * np.nan_to_num(radius)
    off = ok & (offset > tol)
    if off.sum() > OFF_RAY_SHARE * n:
        what = "camera_head_mm, column_angles_deg or range_rows_mm" if rows_known else \
            "camera_head_mm or column_angles_deg"
        raise InvalidSession(path, f"{100 * off.sum() / n:.0f} % of the measured points lie more than "
                                   f"{OFF_RAY_MM:g} mm + {OFF_RAY_PITCHES:g} row pitches + half a column off their "
                                   f"pixel's camera ray (median {np.median(offset[ok]):.3g} mm): the rig's {what} do "
                                   "not match this range")
