"""The rig's work frame on the controller: G54 written and verified, no G92 left, and again after a reset.

Used by :class:`hardware.grbl.GrblMover`.  A soft reset at rest keeps the position (Grbl stays Idle) and runs
the stored startup lines (``$N``, grbl/protocol.c protocol_main_loop): one may set G92 or rewrite G54
(``G10 L2``), which the moves' ``G21G90G54`` do not undo.  On the host build ``$N0=G92X0Y0`` and a stop at rest
sent candidate 2 to machine X -140 instead of -190, and the driver took it as arrived (its reports carry the
new WCO; round 13, /work/grblsim/r13/drv13b.out).  docs/hardware.md, "Machine coordinates and the work offset".
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from hardware.errors import OutsideTravel, ProtocolError
from hardware.grbl_light import light_back_off
from hardware.grbl_progress import HoldWatch
from hardware.grbl_setup import candidate_table, index_ranges, unreachable, work_box

log = logging.getLogger("hardware.grbl")


def apply_work_offset(m: Any, want: tuple[float, float] | None = None) -> None:
    """Clear G92, write the G54 offset ``want`` (mm; default the rig's, None: keep the controller's) when it
    differs, verify it with ``$#``, and keep it as the frame to restore after a reset."""
    want = m.frame.work_offset if want is None else want
    g54 = m._read_offsets()
    if np.any(np.abs(m._g92) > 5e-4):
        m._command("G92.1", m.reply_timeout)
        g54 = m._read_offsets()
    if want is not None and not np.allclose(g54[:2], want, atol=5e-4):
        # in millimetres, whatever the startup lines left: G20 made X-290 inches (r16/n0g20g10.out), G80 error:31
        m._command("G0G21G90G54", m.reply_timeout)
        m._command(f"G10L2P1X{want[0]:.3f}Y{want[1]:.3f}", m.reply_timeout)
        g54 = m._read_offsets()
        if not np.allclose(g54[:2], want, atol=5e-4):
            raise ProtocolError(m.name, f"the work offset did not take: '$#' shows G54 X{g54[0]:.3f} "
                                f"Y{g54[1]:.3f}, the rig needs X{want[0]:.3f} Y{want[1]:.3f}",
                                "check the controller (EEPROM), reconnect and home again")
    with m._cv:
        m._frame_stale, m._g54_set = False, (float(g54[0]), float(g54[1]))
    if m.frame.work_offset is None:
        _follow_g54(m, m._g54_set)


def _follow_g54(m: Any, g54: tuple[float, float]) -> None:
    """Without the rig's ``mover`` block the travel is the controller's G54: homing may have changed it (a
    startup line ``G10 L2``, another program since connect), so the travel and the candidates outside it
    follow (round 14, /work/grblsim/r14/nomover.out: the travel of connect's G54 sent candidate 59 into
    ALARM:2 and refused reachable targets)."""
    before = m.unreachable
    warning = set_travel(m, g54)
    if warning:
        log.warning("%s", warning)
        m.warnings.append(warning)
    elif before and not m.unreachable:
        log.info("%s: every candidate is inside the travel of G54 X%.3f Y%.3f", m.name, *g54)
    elif before != m.unreachable:
        log.info("%s: candidates outside the travel now: %s", m.name, index_ranges(m.unreachable))


def refresh_after_reset(m: Any) -> None:
    """Before a move, after a reset the position survived: let its startup lines' motion end (``G4P0``), then
    :func:`apply_work_offset` with the G54 homing or ``set_origin_here()`` set (their G92 cleared); a light
    they switched on goes off (:func:`hardware.grbl_light.light_back_off`)."""
    with m._cv:
        stale = m._frame_stale
    if stale:
        m._command("G4P0", m.move_timeout, poll=HoldWatch(m, "the motion of its startup lines"))
        apply_work_offset(m, m._g54_set)
    light_back_off(m)


def set_travel(m: Any, offset: tuple[float, float]) -> str:
    """The work travel (``m._box``) for the G54 ``offset`` (mm) and, with homing, the candidates outside it
    (``m.unreachable``); returns the warning naming them when that set is new ("" otherwise).

    Raises
    ------
    SettingsMismatch when no candidate is inside (:func:`hardware.grbl_setup.unreachable`).
    """
    m._box = work_box(m.settings, offset)
    before = m.unreachable
    if not m.settings.get(22):
        m.unreachable = frozenset()
        return _travel_by_hand(m)
    m.unreachable = frozenset(range(len(candidate_table(m.rig))))   # if none is inside, none can be used
    m.unreachable, warning = unreachable(m.name, m.settings, offset, m.rig,
                                         offset_from_rig=m.frame.work_offset is not None)
    return warning if m.unreachable != before else ""


def check_reachable(m: Any, candidate: int | None, x: float, y: float) -> None:
    """Refuse a move to a candidate outside the travel (``m.unreachable``) before anything is sent."""
    if candidate in m.unreachable:
        raise OutsideTravel(m.name, f"candidate {candidate} at ({x:g}, {y:g}) mm is outside the controller's travel "
                            "(left out at connect or homing, see the mover's warnings); nothing was sent",
                            "choose another candidate, or give the controller the travel the warning names and "
                            "reconnect")


def _travel_by_hand(m: Any) -> str:
    """Homing off and no ``mover.work_offset_mm``: machine coordinates start wherever the controller was switched
    on, so the G54 at connect says nothing about where the travel lies, and its box refused every candidate after
    ``set_origin_here(0, 0)`` (factory G54 0: X [-300, 0]; round 14).  Moves are kept within the candidates'
    own box instead, said once; returns that warning ("" without a candidate table)."""
    xy = candidate_table(m.rig)
    if m.frame.work_offset is not None or not len(xy):
        return ""
    m._box = (xy.min(axis=0), xy.max(axis=0))
    (x0, y0), (x1, y1) = m.travel
    return (f"{m.name}: without homing ($22=0) and without mover.work_offset_mm in the rig file the driver cannot "
            f"place the controller's travel: moves are kept within the candidates' box X [{x0:g}, {x1:g}], "
            f"Y [{y0:g}, {y1:g}] mm from the origin set by hand; add the mover block to the rig for the whole travel")
