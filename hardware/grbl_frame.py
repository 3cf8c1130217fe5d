"""The rig's work frame on the controller: G54 written and verified, no G92 left, and again after a reset.

Used by :class:`hardware.grbl.GrblMover`.  A soft reset at rest keeps the position (Grbl stays Idle) and runs
the stored startup lines (``$N``, grbl/protocol.c protocol_main_loop): one may set G92 or rewrite G54
(``G10 L2``), which the moves' ``G21G90G54`` do not undo.  On the host build ``$N0=G92X0Y0`` and a stop at rest
sent candidate 2 to machine X -140 instead of -190, and the driver took it as arrived (its reports carry the
new WCO; round 13, /work/grblsim/r13/drv13b.out).  docs/hardware.md, "Machine coordinates and the work offset".
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hardware.errors import ProtocolError
from hardware.grbl_progress import HoldWatch


def apply_work_offset(m: Any, want: tuple[float, float] | None = None) -> None:
    """Clear G92, write the G54 offset ``want`` (mm; default the rig's, None: keep the controller's) when it
    differs, verify it with ``$#``, and keep it as the frame to restore after a reset."""
    want = m.frame.work_offset if want is None else want
    g54 = m._read_offsets()
    if np.any(np.abs(m._g92) > 5e-4):
        m._command("G92.1", m.reply_timeout)
        g54 = m._read_offsets()
    if want is not None and not np.allclose(g54[:2], want, atol=5e-4):
        m._command(f"G10L2P1X{want[0]:.3f}Y{want[1]:.3f}", m.reply_timeout)
        g54 = m._read_offsets()
        if not np.allclose(g54[:2], want, atol=5e-4):
            raise ProtocolError(m.name, f"the work offset did not take: '$#' shows G54 X{g54[0]:.3f} "
                                f"Y{g54[1]:.3f}, the rig needs X{want[0]:.3f} Y{want[1]:.3f}",
                                "check the controller (EEPROM), reconnect and home again")
    with m._cv:
        m._frame_stale, m._g54_set = False, (float(g54[0]), float(g54[1]))


def refresh_after_reset(m: Any) -> None:
    """Before a move, after a reset the position survived: let its startup lines' motion end (``G4P0``), then
    :func:`apply_work_offset` with the G54 homing or ``set_origin_here()`` set (their G92 cleared)."""
    with m._cv:
        if not m._frame_stale:
            return
    m._command("G4P0", m.move_timeout, poll=HoldWatch(m, "the motion of its startup lines"))
    apply_work_offset(m, m._g54_set)
