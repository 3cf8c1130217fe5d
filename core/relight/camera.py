"""The offline camera of relit images: a pinhole, and the paper's Fig. 12 set-up (:func:`view_camera`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.errors import InvalidInput
from core.relight.relighter import Relighter, _unit
from core.session import rotation_y
from core.textlist import number

#: the paper's Fig. 12: the light (mm) relative to the object centre, in the viewer's frame
FIG12_LIGHT_MM = (0.0, 0.0, 200.0)
#: a virtual light farther than this from the object (mm, any coordinate) lights nothing we could show
MAX_LIGHT_MM = 1e6


def check_light(rel_mm: np.ndarray, what: str = "the light") -> np.ndarray:
    """(3,) float64 light position relative to the object centre (mm), checked.

    Raises InvalidInput naming ``what`` when it is not finite or beyond :data:`MAX_LIGHT_MM`
    (1e308 overflowed the shading into NaN colours).
    """
    v = np.asarray(rel_mm, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(v)) or np.abs(v).max() > MAX_LIGHT_MM:
        raise InvalidInput(f"{what} ({', '.join(f'{x:g}' for x in v)}) mm: not a number, or more than "
                           f"{MAX_LIGHT_MM:g} mm (1 km) from the object; put the light within that")
    return v


def light_inside(x: np.ndarray, n: np.ndarray, light: np.ndarray) -> bool:
    """True when ``light`` (3,) mm is inside the scanned surface (vertices ``x``, outward normals ``n``, (N, 3)).

    Inside means behind the nearest surface point (against its normal) and
    nearer the rotation axis than the surface around it (same height band,
    within 15 degrees of azimuth): what a cylindrical scan sees is star-shaped
    about its axis.
    """
    ok = np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(n), axis=1)
    x, n = x[ok], n[ok]
    if len(x) == 0:
        return False
    i = int(np.argmin(np.sum((x - light) ** 2, axis=1)))
    if float(np.dot(light - x[i], n[i])) >= 0:
        return False
    r, phi = np.hypot(x[:, 0], x[:, 2]), np.arctan2(x[:, 0], x[:, 2])
    if not x[:, 1].min() <= light[1] <= x[:, 1].max():
        return False
    dy = np.abs(x[:, 1] - light[1])
    band = max(float(np.ptp(x[:, 1])) / 20.0, 1.5 * float(dy.min()), 1e-6)   # at least the nearest rows
    dphi = np.abs((phi - np.arctan2(light[0], light[2]) + np.pi) % (2 * np.pi) - np.pi)
    near = (dy <= band) & (dphi <= np.deg2rad(15.0))
    return bool(near.any() and np.hypot(light[0], light[2]) < np.median(r[near]))


def parse_light(text: str, option: str = "--light") -> np.ndarray:
    """``'X,Y,Z'`` mm from the object centre -> (3,) float64 (:func:`check_light`); InvalidInput naming ``option``."""
    try:
        v = np.array([number(x) for x in text.split(",")])
    except ValueError:
        v = np.zeros(0)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InvalidInput(f"{option} must be X,Y,Z in mm relative to the object centre, e.g. 0,0,200; got {text!r}")
    return check_light(v, option)


#: named views: rotation of the object about its vertical axis, degrees (right-handed about +Y).
#: "left" turns the object's front (+Z) to the viewer's left (-X), "right" to the viewer's right.
VIEWS = {"front": 0.0, "left": -90.0, "right": 90.0}
#: the largest view angle taken, degrees (a float holds it to 1e-10 degree; at 1e300 its step is 1e284)
MAX_VIEW_DEG = 1e6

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
    key = str(view).strip().lower()
    if key in VIEWS:
        return VIEWS[key]
    try:
        a = float(view) if isinstance(view, (int, float)) else number(key)
    except ValueError:
        raise InvalidInput(f"unknown view {view!r}: use front, left, right or an angle in degrees",
                           param="view") from None
    if not np.isfinite(a):
        raise InvalidInput(f"view angle must be finite, got {view!r}", param="view")
    if abs(a) > MAX_VIEW_DEG:      # 1e300 degrees turned the object by whatever its float rounding left
        raise InvalidInput(f"view angle must lie within +-{MAX_VIEW_DEG:g} degrees (a turn is 360), got {view!r}",
                           param="view")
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
