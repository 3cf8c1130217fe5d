"""Physical ranges of the numbers a user or a session gives (options, rig values): one table, one check.

A finite number can still be past meaning: ``--th2 1e-300`` estimated no lobe anywhere, ``compare --scale
1e-300`` drew every difference white, a rig's ``light_intensity`` of 1e15 made textures no reader takes, a
``column_angles_deg.step`` of 1e-300 put every column at one angle; each was exit 0.  :data:`RANGES` gives
each such number the range a scanner, its sensor and the method can mean; :func:`problem` says why a value
is outside it, for the caller's one line (an option's, or the rig file's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from core.errors import InvalidInput


@dataclass(frozen=True)
class Range:
    """``lo <= value <= hi`` (in ``unit``), and ``why`` a value outside means nothing."""

    lo: float
    hi: float
    unit: str
    why: str


#: the normals of a scan are no surer than half a degree (the normal window's target, core.scene.normal_window)
_ANGLE = Range(0.5, 89.5, "deg", "a scanned normal resolves no finer angle, and at 90 deg a light grazes the surface")

RANGES: dict[str, Range] = {
    "th1_deg": _ANGLE,
    "th2_deg": _ANGLE,
    "fit_below_deg": _ANGLE,
    "tr": Range(0.01, 1.0, "", "a share of what all candidates reach, from 1 % to all of it"),
    "tr_diffuse": Range(0.01, 1.0, "", "a share of what all candidates reach, from 1 % to all of it"),
    # for a sensor_full_scale of 2 (the default): scaled by 2 / full scale (exposure_range), as textures are
    "exposure": Range(1e-6, 1e6, "", "beyond, every pixel of the picture is black or white"),
    "scale": Range(1e-9, 1e9, "", "the difference drawn white; every estimated value lies within 1e-9 .. 1e9"),
    "rate_mm_s": Range(0.01, 1e5, "mm/s", "no light mover moves slower or faster"),
    # any units (W/sr, DN, photons): what overflows is the 32-bit irradiance I / d^2 and a texture's 32-bit values
    "light_intensity": Range(1e-20, 1e30, "", "the 32-bit irradiance I / d^2 from 1 mm to 100 m away must stay a "
                             "normal float with its 7 digits (1e-30 .. 1e30)"),
    "sensor_full_scale": Range(1e-30, 1e30, "", "32-bit textures must hold a reading from 1e-7 of it (noise) to 1000 "
                               "times it (the reader's bound) as normal floats"),
    "head_mm": Range(-1e5, 1e5, "mm", "100 m from the centre of the scan volume is no place on a scanner"),
    "column_step_deg": Range(1e-4, 360.0, "deg", "columns closer than 1e-4 deg lie at one angle in 64-bit floats"),
}


def problem(name: str, value: float) -> str | None:
    """Why ``value`` is no value of :data:`RANGES`' ``name`` (``"1e-300: outside 0.5 .. 89.5 deg (why)"``),
    or None when it is one (its magnitude, for :data:`RANGES` ``column_step_deg``)."""
    r = RANGES[name]
    v = abs(value) if name == "column_step_deg" else value
    if math.isfinite(v) and r.lo <= v <= r.hi:
        return None
    unit = f" {r.unit}" if r.unit else ""
    return f"{value:g}: outside {r.lo:g} .. {r.hi:g}{unit} ({r.why})"


def exposure_range(full_scale: float) -> tuple[float, float]:
    """The exposures (``render --exposure``) that show a session whose sensor saturates at ``full_scale``: those of
    :data:`RANGES` for the default full scale of 2, scaled with it (a rig in W/m^2/sr reads 1e-9 where DN read 1e3)."""
    r = RANGES["exposure"]
    return r.lo * 2.0 / full_scale, r.hi * 2.0 / full_scale


def check(name: str, value: float, said: str | None = None) -> float:
    """``value``, or :class:`InvalidInput` (``param`` ``name``: the command line names its option) saying
    ``said`` (default ``name``) and :func:`problem`."""
    why = problem(name, value)
    if why is not None:
        raise InvalidInput(f"{said or name} {why}", param=name)
    return value
