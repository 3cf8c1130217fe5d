"""Arcs G2/G3 as Grbl 1.1h makes them: ``gcode.c`` step 3's checks and ``motion_control.c`` mc_arc().

Everything in 32-bit float, as the AVR computes it (its ``double`` is ``float``): positions (3,) mm in the
machine frame.  :func:`check_arc` is gcode.c's arc branch (error 32 no axis word in the plane, 33 the
target is the position (R form) or its radius differs from the offset's by over 0.5 mm, or over 0.005 mm
and 0.1 %, 34 R too small for the chord, 35 no offset word in the plane); :func:`arc_segments` is
mc_arc(): chords of at most ``$12`` (arc_tolerance) deviation, turned by a small-angle rotation corrected
exactly every ``N_ARC_CORRECTION`` segments; the last ends exactly on the target.
docs/hardware.md, "Checked against the real firmware (round 12)".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

F = np.float32
#: the plane's axes (axis_0, axis_1, linear) for G17, G18, G19 (gcode.c)
PLANE_AXES = {17: (0, 1, 2), 18: (2, 0, 1), 19: (1, 2, 0)}
#: config.h: exact sin/cos every N_ARC_CORRECTION segments; nuts_bolts.h ARC_ANGULAR_TRAVEL_EPSILON
N_ARC_CORRECTION = 12
ARC_ANGULAR_TRAVEL_EPSILON = 5e-7
MM_PER_INCH = F(25.4)


@dataclass
class Arc:
    """An arc block once checked: offset (3,) mm from the start to the centre, radius mm, turning sense."""

    offset: np.ndarray
    radius: np.float32
    clockwise: bool
    plane: int


def _hypot(x: np.float32, y: np.float32) -> np.float32:
    """nuts_bolts.c hypot_f(): sqrt(x*x + y*y) in float."""
    return F(math.sqrt(F(F(x * x) + F(y * y))))


def check_arc(motion: int, plane: int, position: np.ndarray, target: np.ndarray, axes: set[int],
              raw: dict[str, float], inches: bool) -> tuple[int, Arc | None]:
    """gcode.c step 3 for G2 (``motion`` 2) / G3 (3): (error, the arc), error 0 when valid.

    ``position``, ``target``: (3,) float32 machine mm; ``axes``: the axis words given; ``raw``: the I J K R
    words as read (the block's units)."""
    a0, a1, _ = PLANE_AXES[plane]
    if not axes:
        return 26, None
    if not axes & {a0, a1}:
        return 32, None
    pos, tgt = position.astype(F), target.astype(F)
    x, y = F(tgt[a0] - pos[a0]), F(tgt[a1] - pos[a1])
    offset = np.zeros(3, dtype=F)
    if "R" in raw:
        if np.array_equal(pos, tgt):
            return 33, None
        r = F(raw["R"])
        r = F(r * MM_PER_INCH) if inches else r
        h = F(F(F(F(4.0) * r) * r) - F(x * x)) - F(y * y)
        if h < 0:
            return 34, None
        with np.errstate(divide="ignore", invalid="ignore"):
            h = F(-F(math.sqrt(h)) / _hypot(x, y))
        h = -h if motion == 3 else h
        if r < 0:
            h, r = -h, -r
        with np.errstate(invalid="ignore"):
            offset[a0] = F(F(0.5) * F(x - F(y * h)))
            offset[a1] = F(F(0.5) * F(y + F(x * h)))
        return 0, Arc(offset, r, motion == 2, plane)
    ijk = {i: F(raw[k]) for i, k in enumerate("IJK") if k in raw}
    if not set(ijk) & {a0, a1}:
        return 35, None
    for i, v in ijk.items():
        offset[i] = F(v * MM_PER_INCH) if inches else v
    target_r = _hypot(F(x - offset[a0]), F(y - offset[a1]))
    r = _hypot(offset[a0], offset[a1])
    delta = F(abs(F(target_r - r)))
    if delta > F(0.005) and (delta > F(0.5) or delta > F(F(0.001) * r)):
        return 33, None
    return 0, Arc(offset, r, motion == 2, plane)


def arc_segments(position: np.ndarray, target: np.ndarray, arc: Arc,
                 tolerance: float) -> tuple[list[np.ndarray], int]:
    """mc_arc(): (the (3,) float32 machine targets of the arc's chords, the last exactly ``target``; mc_arc()'s
    ``segments``, 0 for a single line).  ``tolerance``: ``$12``, mm."""
    a0, a1, lin = PLANE_AXES[arc.plane]
    off, radius, tol = arc.offset.astype(F), F(arc.radius), F(tolerance)
    pos, tgt = position.astype(F).copy(), target.astype(F)
    c0, c1 = F(pos[a0] + off[a0]), F(pos[a1] + off[a1])
    r0, r1 = F(-off[a0]), F(-off[a1])
    rt0, rt1 = F(tgt[a0] - c0), F(tgt[a1] - c1)
    travel = F(math.atan2(F(F(r0 * rt1) - F(r1 * rt0)), F(F(r0 * rt0) + F(r1 * rt1))))
    if arc.clockwise and travel >= -ARC_ANGULAR_TRAVEL_EPSILON:
        travel = F(travel - F(2 * math.pi))
    elif not arc.clockwise and travel <= ARC_ANGULAR_TRAVEL_EPSILON:
        travel = F(travel + F(2 * math.pi))
    chord = F(math.sqrt(F(tol * F(F(F(2.0) * radius) - tol)))) if F(2.0) * radius > tol else F(0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        n = F(abs(F(F(0.5) * travel) * radius)) / chord
    segments = int(math.floor(n)) % 65536 if math.isfinite(n) else 0     # uint16_t
    out: list[np.ndarray] = []
    if segments:
        theta = F(travel / F(segments))
        linear = F(F(tgt[lin] - pos[lin]) / F(segments))
        cos_t = F(F(2.0) - F(theta * theta))
        sin_t = F(F(theta * F(0.16666667)) * F(cos_t + F(4.0)))
        cos_t = F(cos_t * F(0.5))
        count = 0
        for i in range(1, segments):
            if count < N_ARC_CORRECTION:
                ri = F(F(r0 * sin_t) + F(r1 * cos_t))
                r0 = F(F(r0 * cos_t) - F(r1 * sin_t))
                r1, count = ri, count + 1
            else:
                angle = F(F(i) * theta)
                cos_i, sin_i = F(math.cos(angle)), F(math.sin(angle))
                r0 = F(F(-off[a0] * cos_i) + F(off[a1] * sin_i))
                r1 = F(F(-off[a0] * sin_i) - F(off[a1] * cos_i))
                count = 0
            pos[a0], pos[a1] = F(c0 + r0), F(c1 + r1)
            pos[lin] = F(pos[lin] + linear)
            out.append(pos.copy())
    out.append(tgt.copy())
    return out, segments

