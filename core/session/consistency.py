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
#: the median turn (about the axis) between the points of neighbouring columns may differ from the rig's step by
#: this share of the step
TURN_SHARE = 0.5


def _wrap(deg: np.ndarray) -> np.ndarray:
    """Degrees modulo 360 into (-180, 180]."""
    return 180.0 - (180.0 - deg) % 360.0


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
    # a column's width: the step to the next column modulo 360, in (-180, 180] (a step of 360 + 2 degrees is
    # one of 2 degrees, not a column 362 degrees wide that every point would lie within)
    steps = _wrap(np.diff(np.asarray(rig.column_angles_deg, np.float64)))
    step = float(np.deg2rad(np.median(np.abs(steps)))) if steps.size else 0.0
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
    check_column_turn(path, points, ok, steps)


def check_column_turn(path: Path, points: np.ndarray, ok: np.ndarray, steps: np.ndarray) -> None:
    """InvalidSession naming ``path`` unless neighbouring columns' points turn about the axis by the rig's
    ``steps`` (W - 1,) degrees, modulo 180.

    The off-ray test allows half a column's width at the point: with a step of 90 or 180 degrees that is
    the whole object, and any range passed.  A point of column k lies in the plane of its column, at
    azimuth ``phi_k`` or, beyond the axis, ``phi_k + 180``: so the median turn from a column's point to
    the next column's, same row, is the step modulo 180, however wide the columns are.
    """
    if steps.size == 0:
        return
    radius = np.hypot(points[..., 0], points[..., 2])
    far = ok & (np.nan_to_num(radius) > OFF_RAY_MM + 0.1 * np.median(radius[ok]))
    pair = far[:, :-1] & far[:, 1:]
    if pair.sum() < 10:
        return
    azimuth = np.degrees(np.arctan2(points[..., 0], points[..., 2]))           # phi of R(phi) (0, 0, 1)
    turn = np.diff(azimuth, axis=1)[pair]                                       # (n,) degrees
    half = 90.0 - (90.0 - (turn - np.broadcast_to(steps, pair.shape)[pair])) % 180.0    # into (-90, 90]
    miss = float(np.median(np.abs(half)))
    step = float(np.median(np.abs(90.0 - (90.0 - steps) % 180.0)))
    if miss > TURN_SHARE * step + 1e-3:
        raise InvalidSession(path, f"its columns turn by {float(np.median(_wrap(turn))):.4g} degrees from one to "
                                   f"the next (median over the measured points), the rig's column_angles_deg by "
                                   f"{float(np.median(steps)):.4g}: the rig does not match this range")


def check_lights_outside(path: Path, points: np.ndarray, ok: np.ndarray, rig: Rig, lights: list[int]) -> None:
    """InvalidSession naming ``path`` (the manifest) and the first of ``lights`` that lies at or inside the object:
    no farther from the rotation axis than the measured surface reaches at the light's height (within
    :func:`light_band_mm`). As the head turns, such a light passes through the object (on the axis, inside a
    sphere's radius): every column saw it from within, and estimate went on, the light contributing nothing."""
    y = points[..., 1][ok].astype(np.float64)
    order = np.argsort(y)
    y = y[order]
    reach = np.hypot(points[..., 0][ok], points[..., 2][ok]).astype(np.float64)[order]
    band = light_band_mm(rig, points.shape[0])
    for light in lights:
        x, yl, z = (float(c) for c in rig.lights_head[light])
        lo, hi = np.searchsorted(y, [yl - band, yl + band])
        if hi <= lo:
            continue                      # above or below the object: a light over it, even on the axis, is fine
        r, far = float(np.hypot(x, z)), float(reach[lo:hi].max())
        if r <= far:
            raise InvalidSession(path, f"rig: candidate light {light} (lights_head_mm[{light}] = "
                                       f"{[round(c, 3) for c in (x, yl, z)]} mm) is {r:.4g} mm from the rotation "
                                       f"axis, and the measured surface reaches {far:.4g} mm from it at that height: "
                                       f"the light is at or inside the object; the rig does not match this scan")


def light_band_mm(rig: Rig, height: int) -> float:
    """Half the height band (mm) of the surface a light is compared with: a row pitch and 1 mm."""
    heights = rig.row_heights(max(height, 2))
    return 1.0 + abs(float(heights[0] - heights[1]))
