"""Classification of captured pixels: P_diff, P_spec, P_none (docs/method.md, "What a light shows").

In each captured texture every surface pixel is diffuse-only (P_diff),
strongly specular (P_spec) or neither (P_none, not used), by the
measurability tests of :mod:`core.selection.measurability` with the estimated normals
and the light's world position for the pixel's column.  A value that is NaN
or saturated (any channel at or above the rig's ``full_scale``) is P_none
whatever the geometry says: it cannot be trusted.
"""

from __future__ import annotations

from collections.abc import Generator, Sequence
from dataclasses import dataclass

import numpy as np

from core.progress import Progress, relay
from core.scene import SessionGeometry
from core.selection import TH1_DEG, TH2_DEG, predict
from core.session import Rig

#: codes of :attr:`Classification.codes`
P_NONE, P_DIFF, P_SPEC = 0, 1, 2


@dataclass
class Classification:
    """Per captured texture, per pixel.

    Attributes
    ----------
    lights : the k candidate indices, in the order of the first axis.
    diffuse : (k, H, W) bool, P_diff: measurable, theta > th1, value usable.
    specular : (k, H, W) bool, P_spec: measurable, theta < th2, value usable.
    measurable : (k, H, W) bool, eq. (2) (facing camera and light, unshadowed).
    shadowed : (k, H, W) bool, facing camera and light but blocked.
    saturated : (k, H, W) bool, some channel >= full scale.
    theta_deg : (k, H, W) float32, angle between V and the mirror direction; NaN if not measurable.
    th1_deg, th2_deg : thresholds used.
    """

    lights: list[int]
    diffuse: np.ndarray
    specular: np.ndarray
    measurable: np.ndarray
    shadowed: np.ndarray
    saturated: np.ndarray
    theta_deg: np.ndarray
    th1_deg: float
    th2_deg: float

    def fit_observations(self, below_deg: float) -> np.ndarray:
        """(k, H, W) bool: observations the specular fit may use besides P_spec.

        Measurable, unsaturated, finite observations with theta below
        ``below_deg`` (P_spec, and the P_none ones between th2 and
        ``below_deg``, where the lobe still carries signal).
        """
        with np.errstate(invalid="ignore"):
            near = np.nan_to_num(self.theta_deg, nan=np.inf) < float(below_deg)
        return self.specular | (self.measurable & ~self.saturated & near & ~self.diffuse)

    @property
    def codes(self) -> np.ndarray:
        """(k, H, W) uint8: P_NONE 0, P_DIFF 1, P_SPEC 2."""
        c = np.zeros(self.diffuse.shape, np.uint8)
        c[self.diffuse] = P_DIFF
        c[self.specular] = P_SPEC
        return c

    def counts(self) -> dict[str, int]:
        """Observation counts over all textures (for estimation.json)."""
        return {"p_diff": int(self.diffuse.sum()), "p_spec": int(self.specular.sum()),
                "saturated": int(self.saturated.sum()), "shadowed": int(self.shadowed.sum())}


def classify(geom: SessionGeometry, lights: Sequence[int], textures: Sequence[np.ndarray] | np.ndarray,
             th1_deg: float = TH1_DEG, th2_deg: float = TH2_DEG) -> Generator[Progress, None, Classification]:
    """Job: classify every pixel of every captured texture.

    Parameters
    ----------
    geom : the session geometry (estimated normals, range mesh for shadows).
    lights : k candidate indices of the textures.
    textures : k (H, W, 3) float images, in the order of ``lights``.
    th1_deg, th2_deg : diffuse-only and strong-specular thresholds, degrees.

    Yields
    ------
    Progress("classification", lights done, k).

    Returns
    -------
    Classification.
    """
    lights = [int(x) for x in lights]
    if len(lights) != len(textures):
        raise ValueError(f"{len(lights)} lights but {len(textures)} textures")
    rig = geom.rig
    for light in lights:
        rig.check_light(light)
    sub = Rig(rig.column_angles_deg, rig.camera_head, rig.lights_head[lights], rig.light_intensity)
    meas = yield from relay(predict(geom.points, geom.normals, sub, geom.mesh, th1_deg, th2_deg),
                            lambda p: Progress("classification", p.done, p.total))
    tex = np.stack([np.asarray(t, dtype=np.float32) for t in textures]) if lights else \
        np.zeros((0,) + geom.shape + (3,), np.float32)
    with np.errstate(invalid="ignore"):
        saturated = np.any(tex >= rig.full_scale, axis=-1)
    usable = ~np.isnan(tex).any(axis=-1) & ~saturated
    return Classification(lights, meas.diffuse & usable, meas.specular & usable, meas.measurable,
                          meas.shadowed, saturated, meas.theta_deg, float(th1_deg), float(th2_deg))
