"""How the rig's candidate table maps onto Grbl's machine space, and the checks made at connect.

Convention (``docs/hardware.md``): the rig's ``mover_xy_mm`` are work
coordinates (G54).  After homing, Grbl's machine space is negative: 0 at the
switches, ``-$27`` (pull-off) where homing ends, ``-$130``/``-$131`` at the far
end of the travel (soft limits check ``-$13x <= MPos <= 0``).  The rig file's
``mover.work_offset_mm`` = [X, Y] is the G54 offset (``MPos = WPos + offset``)
that the driver writes with ``G10 L2 P1`` after homing and verifies with
``$#``.  A rig without it keeps whatever G54 the controller holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.errors import InvalidRig
from core.session import Rig
from hardware.errors import SettingsMismatch
from hardware.grbl_codes import FIRMWARE_SETTINGS, describe_setting, format_setting

_REQUIRED = (13, 20, 22, 130, 131)
#: limits_go_home() (grbl/limits.c, config.h): the search travels at most 1.5 x the max travel ``$13x``, the
#: locate 5 x the pull-off ``$27``; four phases (search, pull-off, locate, pull-off), each then debounced
HOMING_SEARCH_SCALAR, HOMING_LOCATE_SCALAR, HOMING_PHASES = 1.5, 5.0, 4
#: how far inside the travel a target on its edge is sent, mm (:func:`inside`)
EDGE_MM = 0.001


@dataclass(frozen=True)
class MoverFrame:
    """The rig's light-mover block.

    Attributes
    ----------
    work_offset : (x, y) G54 offset, mm, or None to keep the controller's.
    settings : the controller settings the rig recommends ({N: value}), for the emulator and the docs.
    """

    work_offset: tuple[float, float] | None = None
    settings: dict[int, float] | None = None

    @classmethod
    def from_rig(cls, rig: Rig) -> MoverFrame:
        """Read ``rig.extra["mover"]``; raises InvalidRig naming the bad key."""
        block = rig.extra.get("mover")
        if block is None:
            return cls()
        if not isinstance(block, dict):
            raise InvalidRig("rig: 'mover' must be a JSON object")
        off = block.get("work_offset_mm")
        offset = None
        if off is not None:
            try:
                a = np.asarray(off, dtype=np.float64)
            except (TypeError, ValueError):
                a = np.zeros(0)
            if a.shape != (2,) or not np.all(np.isfinite(a)):
                raise InvalidRig("rig: mover.work_offset_mm must be two numbers [X, Y], mm")
            offset = (float(a[0]), float(a[1]))
        raw = block.get("grbl_settings") or {}
        try:
            settings = {int(str(k).lstrip("$")): float(v) for k, v in raw.items()}
        except (AttributeError, TypeError, ValueError):
            raise InvalidRig("rig: mover.grbl_settings must map '$N' to numbers") from None
        return cls(offset, settings or None)


def candidate_table(rig: Rig) -> np.ndarray:
    """(n, 2) mover XY of every candidate, mm ((0, 2) if the rig has no table)."""
    table = rig.extra.get("mover_xy_mm")
    if table is None:
        return np.zeros((0, 2))
    return np.asarray(table, dtype=np.float64).reshape(-1, 2)


def homing_time_bound(settings: dict[int, float]) -> float:
    """Longest a homing cycle may take before Grbl itself gives up with ``ALARM:8``/``9``, s.

    Every axis is counted as if it homed in a cycle of its own, as slow as the slowest and over the longest
    travel (config.h ``HOMING_CYCLE_x`` groups them, and a group runs at its slowest axis over its longest
    search: the sum is on the safe side), as ``limits_go_home()`` runs it: a search over 1.5 x ``$13x`` and
    two pull-offs of ``$27`` at ``$25``, a locate over 5 x ``$27`` at ``$24`` (rates cut to ``$11x``), a
    ramp of ``v / $12x`` per phase, four ``$26`` debounces (ms).  Missing settings take Grbl's factory values.
    """
    def get(n: int) -> float:
        return float(settings.get(n, FIRMWARE_SETTINGS[n]))

    top = min(get(110 + i) for i in range(3))
    seek, feed = (max(min(get(n), top), 1e-3) / 60.0 for n in (25, 24))
    accel = max(min(get(120 + i) for i in range(3)), 1e-3)
    travel = max(get(130 + i) for i in range(3))
    one = (HOMING_SEARCH_SCALAR * travel + 2 * get(27)) / seek + HOMING_LOCATE_SCALAR * get(27) / feed
    return 3 * (one + (3 * seek + feed) / accel + HOMING_PHASES * get(26) / 1000.0)


def move_time_bound(settings: dict[int, float], span_mm: tuple[float, float]) -> float:
    """Longest a move across ``span_mm`` (X, Y) may take at the controller's rates, s: each axis in turn at
    its ``$11x`` (mm/min) with a ramp up and down at its ``$12x`` (mm/s^2), a quarter more.  A span that is not
    finite (no travel known) is the axis's ``$13x``."""
    t = 0.0
    for i in range(2):
        span = span_mm[i] if math.isfinite(span_mm[i]) else float(settings.get(130 + i, FIRMWARE_SETTINGS[130 + i]))
        v = max(float(settings.get(110 + i, FIRMWARE_SETTINGS[110 + i])), 1e-3) / 60.0
        t += span / v + 2.0 * v / max(float(settings.get(120 + i, FIRMWARE_SETTINGS[120 + i])), 1e-3)
    return 1.25 * t


def inside(v: float, lo: float, hi: float) -> float:
    """``v`` to the micrometre, and at least ``EDGE_MM`` inside ``[lo, hi]`` (the work travel): Grbl adds
    the offsets and compares with ``-$13x`` in 32-bit float, where a target on the edge may come out
    3e-5 mm beyond it (ALARM:2, grbl/system.c system_check_travel_limits())."""
    lo, hi = lo + EDGE_MM, hi - EDGE_MM
    return float(min(max(round(v, 3), lo), hi)) if lo <= hi else v


def arrival_tolerance(settings: dict[int, float], tolerance_mm: float) -> float:
    """``tolerance_mm`` plus half a step on X and Y: Grbl ends on each axis's whole step nearest the
    target (planner.c: ``lround(target * $10x)``), 0.1 mm away at 5 steps/mm."""
    hx, hy = (0.5 / max(settings.get(100 + i, FIRMWARE_SETTINGS[100 + i]), 1e-9) for i in range(2))
    return tolerance_mm + float(np.hypot(hx, hy))


def work_box(settings: dict[int, float], offset: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (2,) work-frame limits, mm: machine ``[-$13x, 0]`` minus the offset."""
    off = np.asarray(offset, dtype=np.float64)
    travel = np.array([settings[130], settings[131]])
    return -travel - off, -off


def check_settings(name: str, settings: dict[int, float]) -> list[str]:
    """Check the controller against the rig; return warnings (the candidates outside the travel are
    :func:`unreachable`'s, checked with homing on).

    Raises
    ------
    SettingsMismatch naming the setting when positions would not be millimetres, or a pull-off that homing
    cannot end with (shorter than a step, longer than an axis's travel).
    """
    missing = [n for n in _REQUIRED if n not in settings]
    if missing:
        raise SettingsMismatch(name, missing[0], f"the '$$' answer lacks {', '.join(f'${n}' for n in missing)}",
                               "check that the controller runs Grbl 1.1")
    if settings[13]:
        raise SettingsMismatch(name, 13, f"{format_setting(13, settings[13])}: it reports inches", "set $13=0")
    warnings = []
    if settings[22]:
        _check_pull_off_steps(name, settings)
        if settings[20]:
            _check_pull_off(name, settings)
        if not settings[20]:
            warnings.append(f"{name}: soft limits are off ($20=0): the driver still refuses targets outside "
                            "the travel, but Grbl itself does not guard it; set $20=1")
    else:
        warnings.append(f"{name}: homing is disabled ($22=0): set the origin by hand with set_origin_here() "
                        "('reflectscan scan --origin-here'; positions are then only as good as that placement), or "
                        "fit limit switches and set $22=1")
    return warnings


def unreachable(name: str, settings: dict[int, float], offset: tuple[float, float], rig: Rig,
                *, offset_from_rig: bool) -> tuple[frozenset[int], str]:
    """The candidates outside the travel (machine ``[-$13x, 0]`` = work XY + ``offset``, mm) and the one warning
    that names them, the worst and the setting that would reach them all ("" when all are inside).  The others
    stay usable: a selection leaves these out and a move or capture naming one is refused (round 14).

    Raises
    ------
    SettingsMismatch (the worst candidate, the setting to change) when no candidate is inside.
    """
    xy = candidate_table(rig)
    if not len(xy):
        return frozenset(), ""
    machine = xy + np.asarray(offset, dtype=np.float64)
    travel = np.array([settings[130], settings[131]])
    out = np.any((machine > 1e-6) | (machine < -travel - 1e-6), axis=1)
    if not out.any():
        return frozenset(), ""
    problem = _travel_problem(name, settings, offset, xy, offset_from_rig)
    if out.all():
        raise problem
    idx = frozenset(int(i) for i in np.flatnonzero(out))
    return idx, (f"{name}: {len(idx)} of {len(xy)} candidates lie outside the controller's travel and are left "
                 f"out (a selection does not choose them, a move or capture naming one is refused): "
                 f"{index_ranges(idx)}; {problem.problem}; to reach them all, {problem.action}")


def index_ranges(idx: frozenset[int] | set[int]) -> str:
    """``{1, 2, 3, 7}`` as ``'1-3, 7'``."""
    runs: list[list[int]] = []
    for i in sorted(idx):
        if runs and i == runs[-1][1] + 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    return ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in runs)


def _travel_problem(name: str, settings: dict[int, float], offset: tuple[float, float], xy: np.ndarray,
                    offset_from_rig: bool) -> SettingsMismatch:
    """The worst candidate outside the travel, as the error that names the setting to change."""
    where = "mover.work_offset_mm in the rig file" if offset_from_rig else "the controller's G54 offset ($#)"
    for axis, setting in ((0, 130), (1, 131)):
        letter = "XY"[axis]
        machine = xy[:, axis] + offset[axis]
        travel = settings[setting]
        worst = int(np.argmax(machine))
        if machine[worst] > 1e-6:
            return SettingsMismatch(name, None, f"candidate {worst} at {letter}={xy[worst, axis]:g} mm would be "
                                    f"at machine {letter}={machine[worst]:.3f} mm, beyond the switches "
                                    f"(machine 0) with the work offset {letter}={offset[axis]:g} mm from {where}",
                                    f"make that offset at most {-xy[:, axis].max():g} mm")
        worst = int(np.argmin(machine))
        if machine[worst] < -travel - 1e-6:
            return SettingsMismatch(name, setting, f"{describe_setting(setting)} = {travel:.3f} is too short for "
                                    f"the rig: candidate {worst} at {letter}={xy[worst, axis]:g} mm needs machine "
                                    f"{letter}={machine[worst]:.3f} mm, outside [-{travel:.3f}, 0]",
                                    f"set ${setting}={-machine[worst]:.3f} or more on the controller "
                                    f"(or change {where})")
    raise AssertionError("a candidate outside the travel on neither axis")


def _check_pull_off(name: str, settings: dict[int, float]) -> None:
    """Homing leaves every axis ``$27`` from its switch (limits.c: machine ``-$27``, or ``-$13x + $27`` for the
    axes of ``$23``) and the driver never moves Z: a pull-off longer than an axis's travel leaves it outside
    ``[-$13x, 0]``, where soft limits (``$20=1``) refuse every later move with ALARM:2, whose unlock() only
    leads to the next (round 13, /work/grblsim/r13/shortz2.out: ``$132=0.5``)."""
    pull = float(settings.get(27, FIRMWARE_SETTINGS[27]))
    for axis in range(3):
        travel = float(settings.get(130 + axis, FIRMWARE_SETTINGS[130 + axis]))
        if pull > travel + 1e-6:
            letter = "XYZ"[axis]
            raise SettingsMismatch(name, 130 + axis, f"{describe_setting(130 + axis)} = {travel:.3f} is shorter "
                                   f"than the homing pull-off $27={pull:.3f}: homing leaves {letter} outside its "
                                   "travel and, with soft limits on ($20=1), Grbl refuses every move with ALARM:2",
                                   f"set ${130 + axis}={pull:.3f} or more (or $27 below {travel:.3f}) on the "
                                   "controller")


def _check_pull_off_steps(name: str, settings: dict[int, float]) -> None:
    """Homing ends with a pull-off of ``$27`` mm from the switches and fails with ALARM:8 when a switch is still
    pressed (limits.c): a pull-off under half a step on an axis moves it not at all, so every homing fails
    (round 16, /work/grblsim/r16/pull0.out: ``$27=0``, ALARM:8 at each ``$H``)."""
    pull = float(settings.get(27, FIRMWARE_SETTINGS[27]))
    for axis in range(3):
        steps = float(settings.get(100 + axis, FIRMWARE_SETTINGS[100 + axis]))
        if round(pull * steps) < 1:
            raise SettingsMismatch(name, 27, f"the homing pull-off {format_setting(27, pull)} is less than a step "
                                   f"on {'XYZ'[axis]} (${100 + axis}={steps:g} steps/mm): homing leaves the "
                                   "switches pressed and Grbl fails every homing with ALARM:8",
                                   "set $27=1.000 (mm, Grbl's default) or more on the controller")
