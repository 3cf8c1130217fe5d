"""Grbl 1.1h's look-ahead (``planner.c``): junction speeds and the backward/forward passes.

Speeds mm/s, accelerations mm/s^2, squared speeds mm^2/s^2 (Grbl computes in mm/min; the ratios are the
same).  A block's entry speed is capped by its junction with the previous block (``$11``, the junction
deviation: ``v^2 = a j sin(theta/2) / (1 - sin(theta/2))``, ``a`` the acceleration along the change of
direction under ``$12x``), by its own and the previous block's nominal speed, and by what the blocks
after it can brake from (backward pass, the last one ending at rest) and what the one before can reach
(forward pass, the first one's entry fixed: its present speed, or 0 from rest).
docs/hardware.md, "Checked against the real firmware (round 12)".
"""

from __future__ import annotations

import math

import numpy as np

#: planner blocks (``[OPT:V,15,...]``: BLOCK_BUFFER_SIZE - 1)
PLANNER_BLOCKS = 15

#: nuts_bolts.h SOME_LARGE_VALUE (a reversal's junction: no limit but the nominal speeds)
SOME_LARGE_VALUE = 1.0e38


def axis_limited(direction: np.ndarray, per_axis: np.ndarray) -> float:
    """``min_i(per_axis_i / |u_i|)`` over the axes that move; inf if none moves (limit_value_by_axis_maximum())."""
    u = np.abs(direction)
    used = u > 1e-12
    return float(np.min(per_axis[used] / u[used])) if used.any() else math.inf


def junction_speed_sq(prev_u: np.ndarray, u: np.ndarray, accels: np.ndarray, deviation: float) -> float:
    """plan_buffer_line(): the largest squared speed through the corner from unit vector ``prev_u`` (3,) to
    ``u`` (3,); ``accels`` (3,) ``$120``-``$122`` mm/s^2, ``deviation`` ``$11`` mm."""
    cos_theta = -float(np.dot(prev_u, u))
    if cos_theta > 0.999999:
        return 0.0                           # MINIMUM_JUNCTION_SPEED: a reversal of direction stops
    if cos_theta < -0.999999:
        return SOME_LARGE_VALUE              # straight on
    turn = u - prev_u
    accel = axis_limited(turn / float(np.linalg.norm(turn)), accels)
    sin_half = math.sqrt(0.5 * (1.0 - cos_theta))
    return max(0.0, accel * deviation * sin_half / (1.0 - sin_half))


def entry_speeds_sq(first_sq: float, max_entry_sq: list[float], lengths: list[float],
                    accels: list[float]) -> list[float]:
    """planner_recalculate(): the blocks' squared entry speeds, the first one's fixed at ``first_sq``.

    ``max_entry_sq``, ``lengths`` (mm), ``accels`` (mm/s^2): one per block; the last block ends at rest."""
    n = len(lengths)
    entry = [0.0] * n
    exit_sq = 0.0
    for i in range(n - 1, 0, -1):            # backward: what each block can brake from
        entry[i] = exit_sq = min(max_entry_sq[i], exit_sq + 2.0 * accels[i] * lengths[i])
    entry[0] = first_sq
    for i in range(n - 1):                   # forward: what each block can reach
        entry[i + 1] = min(entry[i + 1], entry[i] + 2.0 * accels[i] * lengths[i])
    return entry
