"""Variants of the rig's light panel, for studying what bounds the coverage (``docs/rig.md``).

:func:`panel_variant` moves the camera (the panel stays ``gap_mm`` in front of
it), lays the panel wide instead of tall and scales its pitch, keeping the
light strength at the object what it was (``I ~ d^2``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.errors import InvalidInput
from core.session import Rig


@dataclass(frozen=True)
class Panel:
    """One panel set-up: camera distance from the axis (mm), ``tall`` or ``wide``, pitch (mm)."""

    camera_mm: float = 500.0
    orientation: str = "tall"
    pitch_mm: float = 50.0

    @property
    def label(self) -> str:
        return f"camera {self.camera_mm:g} mm, {self.orientation}, pitch {self.pitch_mm:g} mm"


def panel_variant(rig: Rig, panel: Panel, *, gap_mm: float = 20.0, base_pitch_mm: float = 50.0) -> Rig:
    """The rig with its camera at ``panel.camera_mm`` on +Z, the panel ``gap_mm`` in front, laid out as asked.

    The candidate grid keeps its index order; ``wide`` swaps the panel's x
    and y (10 columns x 6 rows), the pitch scales the grid about its centre.
    Raises InvalidInput for a camera inside the panel gap, an unknown
    orientation or a pitch that is not positive.
    """
    if panel.orientation not in ("tall", "wide"):
        raise InvalidInput(f"panel orientation must be tall or wide, got {panel.orientation!r}")
    if not (panel.camera_mm > gap_mm and panel.pitch_mm > 0):
        raise InvalidInput(f"camera distance {panel.camera_mm:g} mm must exceed the panel gap {gap_mm:g} mm "
                           f"and the pitch {panel.pitch_mm:g} mm must be positive")
    lights = rig.lights_head.copy()
    centre = lights[:, :2].mean(axis=0)
    lights[:, :2] = centre + (lights[:, :2] - centre) * (panel.pitch_mm / base_pitch_mm)
    if panel.orientation == "wide":
        lights[:, [0, 1]] = lights[:, [1, 0]]
    lights[:, 2] = panel.camera_mm - gap_mm
    cam = np.array([0.0, 0.0, panel.camera_mm])
    scale = (panel.camera_mm / float(np.linalg.norm(rig.camera_head))) ** 2
    return Rig(rig.column_angles_deg.copy(), cam, lights, rig.light_intensity * scale, dict(rig.extra),
               rig.column_spec)
