"""What each candidate light would show, predicted from geometry alone.

docs/method.md, "What a light shows": for pixel i and light l, with unit V, L, N and
the light at its world position for the pixel's column,

- measurable: ``N.V > 0``, ``N.L > 0`` and the segment to the light is not
  blocked by the mesh built from the range data (never by any other mesh);
- diffuse-only: ``theta > th1``; strong specular: ``theta < th2``, with
  ``theta`` the angle between V and the mirror direction of L
  (:func:`core.scene.shading.specular_angle`).

Shadow rays of several lights go to embree in one batch.
"""

from __future__ import annotations

import math
from collections.abc import Generator, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from core import limits
from core.errors import InvalidInput
from core.progress import Progress, run
from core.scene import RangeMesh, RayScene, dot, specular_angle
from core.session import Rig
from core.textlist import names

TH1_DEG = 20.0
TH2_DEG = 8.0
#: rays per embree batch (several lights at once)
CHUNK_RAYS = 1 << 20


def check_angles(th1_deg: float, th2_deg: float) -> None:
    """Raise :class:`InvalidInput` unless ``th2 < th1``, both in :data:`core.limits.RANGES` (0.5 .. 89.5 deg):
    the thresholds a selection or an estimation of ours takes (the command line's, the window's)."""
    for name, v in (("th1", th1_deg), ("th2", th2_deg)):
        limits.check(f"{name}_deg", v, name)
    check_classes(th1_deg, th2_deg)


def check_classes(th1_deg: float, th2_deg: float) -> None:
    """Raise :class:`InvalidInput` unless ``0 <= th2 < th1 < 90`` deg: thresholds that classify at all.  What a
    results file records is held to this, not to :func:`check_angles`: another lab's tool may have estimated with
    a th2 of 0.2 deg, which ``info`` and the pixel inspector must still read."""
    for name, v in (("th1", th1_deg), ("th2", th2_deg)):
        if not (math.isfinite(v) and 0 <= v < 90):
            raise InvalidInput(f"{name} {v:g}: outside 0 .. 90 deg (an angle from the mirror direction that "
                               f"classifies: 90 deg or more is no specular angle a lobe is told by)",
                               param=f"{name}_deg")
    if not th2_deg < th1_deg:
        raise InvalidInput(f"th2 ({th2_deg:g} deg) must be smaller than th1 ({th1_deg:g} deg)",
                           param="th1_deg,th2_deg")


@dataclass
class Measurability:
    """Per-light, per-pixel prediction.

    Attributes
    ----------
    surface : (H, W) bool, pixels with a measured point (the pixels counted);
        those without a normal are never measurable.
    measurable : (n_lights, H, W) bool, eq. (2).
    shadowed : (n_lights, H, W) bool, facing camera and light but blocked.
    theta_deg : (n_lights, H, W) float32 degrees; NaN where not measurable.
    th1_deg, th2_deg : thresholds of :attr:`diffuse` and :attr:`specular`.
    """

    surface: np.ndarray
    measurable: np.ndarray
    shadowed: np.ndarray
    theta_deg: np.ndarray
    th1_deg: float = TH1_DEG
    th2_deg: float = TH2_DEG

    @property
    def n_lights(self) -> int:
        return int(self.measurable.shape[0])

    @property
    def diffuse(self) -> np.ndarray:
        """(n_lights, H, W) bool: measurable and ``theta > th1`` (eq. 3)."""
        with np.errstate(invalid="ignore"):
            return self.measurable & (self.theta_deg > self.th1_deg)

    @property
    def specular(self) -> np.ndarray:
        """(n_lights, H, W) bool: measurable and ``theta < th2`` (eq. 4)."""
        with np.errstate(invalid="ignore"):
            return self.measurable & (self.theta_deg < self.th2_deg)

    def with_thresholds(self, th1_deg: float, th2_deg: float) -> Measurability:
        """The same prediction classified with other thresholds (no ray is cast again)."""
        check_classes(th1_deg, th2_deg)
        return Measurability(self.surface, self.measurable, self.shadowed, self.theta_deg,
                             float(th1_deg), float(th2_deg))

    def without(self, lights: Iterable[int]) -> Measurability:
        """The same prediction with candidates ``lights`` measuring nothing (a selection never chooses them).

        Raises
        ------
        InvalidInput for an index outside ``0 .. n_lights - 1``.
        """
        drop = sorted({int(x) for x in lights})
        if not drop:
            return self
        if drop[0] < 0 or drop[-1] >= self.n_lights:
            raise InvalidInput(f"excluded lights {names(drop)}: candidates are 0..{self.n_lights - 1}")
        keep = np.ones(self.n_lights, bool)
        keep[drop] = False
        return Measurability(self.surface, self.measurable & keep[:, None, None], self.shadowed, self.theta_deg,
                             self.th1_deg, self.th2_deg)


def predict(points: np.ndarray, normals: np.ndarray, rig: Rig, mesh: RangeMesh,
            th1_deg: float = TH1_DEG, th2_deg: float = TH2_DEG, *, lift_mm: float | None = None,
            chunk_rays: int = CHUNK_RAYS) -> Generator[Progress, None, Measurability]:
    """Predict measurability for every candidate light of ``rig``.

    Parameters
    ----------
    points : (H, W, 3) float mm, world frame; NaN where invalid.
    normals : (H, W, 3) unit, oriented towards the camera; NaN where invalid.
    rig : the head (its ``W`` columns match the image).
    mesh : the range mesh of ``points``; its ray scene casts the shadows.
    th1_deg, th2_deg : diffuse-only and strong-specular thresholds, degrees.
    lift_mm : shadow rays start this far along N above the point; default
        half the mesh's median edge, so the ray clears its own patches.
    chunk_rays : about this many shadow rays per embree call.

    Yields
    ------
    Progress("shadows", lights done, n_lights).

    Returns
    -------
    Measurability.
    """
    check_classes(th1_deg, th2_deg)     # the options' range is the callers' (a results file may record any)
    pts = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    h, w = pts.shape[:2]
    if rig.width != w:
        raise InvalidInput(f"the rig has {rig.width} columns but the range image is {w} wide")
    if rig.n_lights == 0:
        raise InvalidInput("the rig has no candidate light")
    surface = ~np.isnan(pts[..., 0])
    idx = np.flatnonzero(surface & ~np.isnan(nrm[..., 0]))
    x, n = pts.reshape(-1, 3)[idx], nrm.reshape(-1, 3)[idx]
    col = idx % w
    view = rig.camera_world()[col] - x
    view /= np.linalg.norm(view, axis=1, keepdims=True)
    nv = dot(n, view)
    lift = 0.5 * mesh.median_edge_mm if lift_mm is None else float(lift_mm)
    origin = x + lift * n
    lights_world = rig.lights_world()                          # (n_lights, W, 3)
    n_l = rig.n_lights
    npix = len(idx)
    measurable = np.zeros((n_l, npix), bool)                  # compact: surface pixels with a normal
    shadowed = np.zeros((n_l, npix), bool)
    theta = np.full((n_l, npix), np.nan, np.float32)
    scene = mesh.scene() if npix else None
    per_chunk = max(1, chunk_rays // max(npix, 1))
    for start in range(0, n_l, per_chunk):
        ls = slice(start, min(n_l, start + per_chunk))
        _shadow_chunk(scene, x, n, view, nv, origin, lights_world[ls][:, col], measurable[ls], shadowed[ls], theta[ls])
        yield Progress("shadows", ls.stop, n_l)

    def full(compact: np.ndarray, fill) -> np.ndarray:
        return _full_image(compact, idx, (h, w), fill)

    return Measurability(surface, full(measurable, False), full(shadowed, False), full(theta, np.nan),
                         float(th1_deg), float(th2_deg))


def _shadow_chunk(scene: RayScene | None, x: np.ndarray, n: np.ndarray, view: np.ndarray, nv: np.ndarray,
                  origin: np.ndarray, lw: np.ndarray, measurable: np.ndarray, shadowed: np.ndarray,
                  theta: np.ndarray) -> None:
    """Fill ``measurable``, ``shadowed`` and ``theta`` (c, P) for c lights at ``lw`` (c, P, 3) mm.

    ``x``, ``n``, ``view``, ``origin`` (P, 3) and ``nv`` (P,) are the surface pixels' points,
    normals, unit view vectors, shadow-ray origins and N.V; ``theta`` is in degrees.
    """
    npix = len(x)
    lv = lw - x[None]
    lv /= np.linalg.norm(lv, axis=2, keepdims=True)
    front = (np.einsum("pi,cpi->cp", n, lv) > 0) & (nv > 0)[None]
    lin = np.flatnonzero(front)                            # flat (light, pixel) indices
    pi = lin % npix
    o = np.take(origin, pi, axis=0)
    seg = np.take(lw.reshape(-1, 3), lin, axis=0) - o
    dist = np.linalg.norm(seg, axis=1)
    blocked = np.zeros(len(lin), bool)
    if len(lin) and scene is not None:                     # a scene exists whenever there are pixels
        blocked = scene.occluded(o, seg / dist[:, None], dist)
    lit = ~blocked
    measurable.reshape(-1)[lin[lit]] = True
    shadowed.reshape(-1)[lin[blocked]] = True
    pl = pi[lit]
    th = np.degrees(specular_angle(np.take(n, pl, axis=0), np.take(view, pl, axis=0),
                                   np.take(lv.reshape(-1, 3), lin[lit], axis=0)))
    theta.reshape(-1)[lin[lit]] = th


def _full_image(compact: np.ndarray, idx: np.ndarray, shape: tuple[int, int], fill) -> np.ndarray:
    """(n_l, H, W) from (n_l, P) values at the flat pixel indices ``idx``; ``fill`` elsewhere."""
    out = np.full((compact.shape[0], shape[0] * shape[1]), fill, compact.dtype)
    out[:, idx] = compact
    return out.reshape(compact.shape[0], *shape)


def predict_lights(points: np.ndarray, normals: np.ndarray, rig: Rig, mesh: RangeMesh,
                   lights: Sequence[int], th1_deg: float = TH1_DEG, th2_deg: float = TH2_DEG,
                   **kw) -> Measurability:
    """:func:`predict` for a few candidates only (rows in the order of ``lights``)."""
    for light in lights:
        rig.check_light(light)
    sub = Rig(rig.column_angles_deg, rig.camera_head, rig.lights_head[list(lights)], rig.light_intensity)
    return run(predict(points, normals, sub, mesh, th1_deg, th2_deg, **kw))
